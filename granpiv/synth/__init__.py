"""granpiv.synth: renders MD trajectories into frames and ground truth (see docs/architecture.md).

The public names are imported lazily so that ``import granpiv.synth`` stays light (numba, cv2 and
h5py load only when a renderer or writer is used).
"""

from granpiv._lazy import lazy_exports

_EXPORTS = {
    "render_disks": "granpiv.synth.render",
    "Renderer": "granpiv.synth.render",
    "Realism": "granpiv.synth.realism",
    "get_realism": "granpiv.synth.realism",
    "PRESETS": "granpiv.synth.realism",
    "Camera": "granpiv.synth.camera",
    "MDScale": "granpiv.synth.camera",
    "camera_from_config": "granpiv.synth.camera",
    "CAMERA_SCHEMA": "granpiv.synth.camera",
    "FrameTruth": "granpiv.synth.truth",
    "frame_truth": "granpiv.synth.truth",
    "make_video": "granpiv.synth.video",
    "VideoResult": "granpiv.synth.video",
    "SyntheticVideo": "granpiv.synth.video",
    "simulate_video": "granpiv.synth.video",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
