"""A campaign's list of videos: the TOML manifest, or videos and folders named on the command line.

Manifest (paths relative to the manifest file)::

    [defaults]
    config = "paper"             # any analyze config (a file, or a packaged name)
    px_per_cm = 12.5
    fps = 100
    frames = "0:800"
    [defaults.settings.jamming]  # any config section/key, laid over the config
    velocity_fraction = 0.5

    [[video]]
    path = "runs/2013-05-14_a.cine"
    label = "a"                  # default: the file's stem, made unique
    frames = "0:800"
    [video.settings.binarize]    # per-video overrides, laid over the defaults' settings
    level = 60

Unknown keys are errors naming the key; every video's effective configuration is built (and
checked) here, before any work starts.
"""

from __future__ import annotations

import copy
import hashlib
import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from granpiv.config import merge, read_toml
from granpiv.errors import ConfigError, InputError

#: the [defaults] table; a default of None accepts a table (checked by the config's schema)
DEFAULTS_SCHEMA: dict[str, Any] = {
    "config": "",
    "px_per_cm": 0.0,
    "fps": 0.0,
    "frames": "",
    "settings": None,
}
#: one [[video]] table
VIDEO_SCHEMA: dict[str, Any] = {**DEFAULTS_SCHEMA, "path": "", "label": ""}
MANIFEST_SCHEMA: dict[str, Any] = {"defaults": DEFAULTS_SCHEMA, "video": None}

#: video containers a folder given to ``granpiv batch`` is searched for
VIDEO_SUFFIXES = (".cine", ".avi", ".mp4", ".mov", ".mkv", ".h5", ".hdf5")
IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".bmp", ".jpg", ".jpeg")
FRAMES_RE = re.compile(r"^\s*-?\d*\s*:\s*-?\d*\s*$")  # "A:B", as --frames


@dataclass(frozen=True)
class Job:
    """One video of a campaign, with everything needed to analyse it anywhere.

    Attributes
    ----------
    label : str
        Unique name; the result is ``<out>/<label>.result.h5``.
    path : str
        Absolute path of the video file or image folder.
    config : dict
        The effective analyze configuration (checked).
    config_text : str
        The TOML of the config file and the overrides, stored in the result.
    frames : str or None
        ``"A:B"`` as ``--frames``.
    px_per_cm, fps : float or None
        Overrides of the scale and the frame rate.
    """

    label: str
    path: str
    config: dict = field(hash=False)
    config_text: str = ""
    frames: str | None = None
    px_per_cm: float | None = None
    fps: float | None = None

    def key(self, input_sha256: str) -> str:
        """What a complete result must match to be reused: the input's content, the
        effective configuration (``[pipeline] jobs`` aside, it changes no number), the frame
        range, scale, frame rate and the pipeline's revision (SHA-256, hex)."""
        from granpiv.pipeline import PIPELINE_REVISION

        cfg = copy.deepcopy(self.config)
        cfg.get("pipeline", {}).pop("jobs", None)
        blob = json.dumps(
            {
                "input_sha256": input_sha256,
                "config": cfg,
                "frames": self.frames,
                "px_per_cm": self.px_per_cm,
                "fps": self.fps,
                "pipeline_revision": PIPELINE_REVISION,
            },
            sort_keys=True,
            default=str,
        )
        return hashlib.sha256(blob.encode()).hexdigest()


def _label_of(path: Path) -> str:
    p = Path(str(path).rstrip("/"))
    name = p.name if p.is_dir() else p.stem
    if name.endswith(".result"):
        name = name[: -len(".result")]
    return re.sub(r"[^A-Za-z0-9._+-]+", "_", name) or "video"


def unique_labels(labels: Sequence[str]) -> list[str]:
    """Labels made unique by appending ``-2``, ``-3``, ... to repeats (first one kept)."""
    seen: set[str] = set(labels)
    count: dict[str, int] = {}
    out = []
    for lab in labels:
        if lab not in count:
            count[lab] = 1
            out.append(lab)
            continue
        k = count[lab]
        while True:
            k += 1
            cand = f"{lab}-{k}"
            if cand not in seen:
                break
        count[lab] = k
        seen.add(cand)
        out.append(cand)
    return out


def _effective(config: str, settings: Mapping | None, where: str) -> tuple[dict, str]:
    from granpiv.pipeline import load_config

    try:
        cfg, text = load_config(config or None, overrides=dict(settings or {}))
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    if settings:
        text = (text + "\n" if text else "") + "# campaign settings laid over the config\n"
        text += "# " + json.dumps(settings, sort_keys=True)
    return cfg, text


def _deep_update(base: dict, over: Mapping) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = _deep_update(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _opt(value, cast=float):
    return cast(value) if value not in ("", 0, 0.0, None) else None


def _resolve_config(value: str, base: Path) -> str:
    from granpiv.pipeline import PACKAGED_CONFIGS

    if not value:
        return ""
    p = Path(value)
    if not p.is_absolute() and not (value in PACKAGED_CONFIGS and not (base / p).exists()):
        p = base / p
    return str(p)


def read_manifest(path: str | Path) -> list[Job]:
    """The jobs of a TOML manifest (see the module docstring).

    Raises
    ------
    ConfigError
        Unknown or ill-typed keys (named), a video without a path, bad settings.
    """
    mpath = Path(path)
    data, _ = read_toml(mpath)
    where = f"manifest {mpath}"
    try:
        top = merge(MANIFEST_SCHEMA, data)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    base = mpath.resolve().parent
    defaults = top["defaults"]
    dset = defaults["settings"] or {}
    if not isinstance(dset, Mapping):
        raise ConfigError(f"{where}: 'defaults.settings' must be a table")
    videos = top["video"]
    if videos is None:
        raise ConfigError(f"{where}: no [[video]] tables")
    if not isinstance(videos, list) or not all(isinstance(v, Mapping) for v in videos):
        raise ConfigError(f"{where}: 'video' must be [[video]] tables")
    raw = []
    for i, v in enumerate(videos):
        vw = f"{where}, video {i + 1}"
        try:
            vv = merge(VIDEO_SCHEMA, v, prefix=f"video[{i + 1}].")
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        if not vv["path"]:
            raise ConfigError(f"{vw}: 'path' is missing")
        for fr in (vv["frames"], defaults["frames"]):
            if fr and not FRAMES_RE.match(fr):
                raise ConfigError(f"{vw}: frames must be 'A:B' (frame indices), got {fr!r}")
        if vv["settings"] is not None and not isinstance(vv["settings"], Mapping):
            raise ConfigError(f"{vw}: 'video.settings' must be a table")
        p = Path(vv["path"])
        p = p if p.is_absolute() else base / p
        raw.append((vv, p))
    labels = unique_labels([vv["label"] or _label_of(p) for vv, p in raw])
    explicit = [vv["label"] for vv, _ in raw if vv["label"]]
    if len(set(explicit)) != len(explicit):
        dup = sorted({x for x in explicit if explicit.count(x) > 1})
        raise ConfigError(f"{where}: labels given twice: {', '.join(dup)}")
    jobs = []
    for (vv, p), label in zip(raw, labels, strict=True):
        config = _resolve_config(vv["config"] or defaults["config"], base)
        settings = _deep_update(dset, vv["settings"] or {})
        cfg, text = _effective(config, settings, f"{where}, video '{label}'")
        jobs.append(
            Job(
                label=label,
                path=str(p.resolve()),
                config=cfg,
                config_text=text,
                frames=vv["frames"] or defaults["frames"] or None,
                px_per_cm=_opt(vv["px_per_cm"] or defaults["px_per_cm"]),
                fps=_opt(vv["fps"] or defaults["fps"]),
            )
        )
    return jobs


def _has_images(folder: Path) -> bool:
    return any(q.suffix.lower() in IMAGE_SUFFIXES and q.is_file() for q in folder.iterdir())


def _is_result(p: Path) -> bool:
    """A granpiv result (or its .partial), never a video, though it may be HDF5."""
    name = p.name.lower()
    if name.endswith((".result.h5", ".partial", ".tmp")) or name.startswith("."):
        return True
    if p.suffix.lower() in (".h5", ".hdf5"):
        try:
            import h5py

            with h5py.File(p, "r") as f:
                return "fingerprint" in f.attrs or "ensemble" in f
        except OSError:
            return False  # not readable as HDF5: let the reader say why
    return False


def expand_inputs(paths: Sequence[str | Path]) -> list[Path]:
    """Videos named on the command line: a video file, an image folder (one video), or a
    folder of videos and image folders (each one video; result files are skipped)."""
    out: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if not p.exists():
            if any(c in str(raw) for c in "*?["):
                out.append(p)  # a glob of frames: the image-sequence reader expands it
                continue
            raise InputError(f"no such video or folder: {p}")
        if p.is_file():
            out.append(p)
            continue
        if _has_images(p):
            out.append(p)
            continue
        found = []
        for q in sorted(p.iterdir()):
            if q.is_dir() and not q.name.startswith(".") and _has_images(q):
                found.append(q)
            elif q.is_file() and q.suffix.lower() in VIDEO_SUFFIXES and not _is_result(q):
                found.append(q)
        if not found:
            kinds = " ".join(VIDEO_SUFFIXES)
            raise InputError(f"no videos ({kinds}) or image folders in {p}")
        out.extend(found)
    return out


def jobs_from_paths(
    paths: Sequence[str | Path],
    *,
    config: str | None = None,
    frames: str | None = None,
    px_per_cm: float | None = None,
    fps: float | None = None,
) -> list[Job]:
    """The short form ``granpiv batch VIDEO_OR_FOLDER... -c CONFIG``: one job per video."""
    videos = expand_inputs(paths)
    if not videos:
        raise InputError("no videos given")
    cfg, text = _effective(config or "", None, f"config {config}")
    labels = unique_labels([_label_of(v) for v in videos])
    return [
        Job(
            label=lab,
            path=str(v.resolve()) if v.exists() else str(v.absolute()),
            config=copy.deepcopy(cfg),
            config_text=text,
            frames=frames,
            px_per_cm=px_per_cm,
            fps=fps,
        )
        for v, lab in zip(videos, labels, strict=True)
    ]
