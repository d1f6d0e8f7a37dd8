"""Everything that touches a file format: frames in, results and trajectories out.

``open_frames(path)`` picks the reader by content (magic bytes), then by
suffix; a folder or a glob is an image sequence.
"""

from granpiv.io.base import FrameSource

__all__ = ["FrameSource", "open_frames"]


def __getattr__(name):
    # Readers import numpy/cv2/h5py; keep ``import granpiv.io`` light.
    if name == "open_frames":
        from granpiv.io.open import open_frames

        return open_frames
    raise AttributeError(name)
