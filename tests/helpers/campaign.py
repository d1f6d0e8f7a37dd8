"""Small synthetic campaigns for the campaign tests and benchmark: toy collisions
(tests/helpers/toy.py, rendered with granpiv.synth) as .cine files and PNG folders."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tests.helpers.toy import make_toy

PX_PER_CM = 12.5
FPS = 100.0


def toy_frames(seed: int = 7, *, v0: float = 40.0, n_frames: int = 30) -> np.ndarray:
    """(n, h, w) uint8 frames of one toy collision (the seed moves the late drift)."""
    return make_toy(cols=6, front_speed=60.0, n_frames=n_frames, seed=seed, v0=v0).frames


def write_toy_cine(path: Path, seed: int = 7, **kw) -> Path:
    from granpiv.io.cine_writer import write_cine

    write_cine(path, toy_frames(seed, **kw), fps=FPS)
    return path


def write_toy_pngs(folder: Path, seed: int = 7, **kw) -> Path:
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    for i, fr in enumerate(toy_frames(seed, **kw)):
        cv2.imwrite(str(folder / f"frame_{i:04d}.png"), fr)
    (folder / "granpiv.toml").write_text(f"fps = {FPS}\npx_per_cm = {PX_PER_CM}\n")
    return folder


def write_broken(path: Path) -> Path:
    path.write_bytes(b"CI" + b"\0" * 40)
    return path
