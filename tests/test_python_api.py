"""The Python API of issue 10: open_frames, slicing, ArrayFrames, from_pims, piv_video in cm/s,
partial configs, the README's example, and numba's cache outside the package."""

from __future__ import annotations

import os
import pickle
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import granpiv
from granpiv.errors import InputError
from granpiv.io import ArrayFrames, FrameSlice, from_pims

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_frames"
PX_PER_CM = 12.5  # sample_frames/granpiv.toml


def _frames(n=12, h=64, w=96, seed=3):
    from tests.helpers.scenes import random_disks, render

    rng = np.random.default_rng(seed)
    pts = random_disks(rng, 40, (h + 40, w + 40)) - 20.0
    vel = np.array([150.0, -60.0])  # px/s
    times = np.arange(n) / 100.0
    frames = np.stack(
        [np.round(220 * render(pts + vel * t, 8.0, (h, w)) + 20).astype(np.uint8) for t in times]
    )
    return frames, times, vel


def test_top_level_names():
    for name in ("open_frames", "piv_video", "analyze_video", "ArrayFrames", "from_pims"):
        assert callable(getattr(granpiv, name))
    assert granpiv.io.ArrayFrames is ArrayFrames
    with pytest.raises(AttributeError):
        granpiv.no_such_thing  # noqa: B018


def test_slicing_gives_sources_of_those_frames_with_their_times():
    src = granpiv.open_frames(SAMPLE)
    part = src[2:6]
    assert isinstance(part, FrameSlice) and len(part) == 4
    np.testing.assert_array_equal(part.times, src.times[2:6])
    for k in range(4):
        np.testing.assert_array_equal(part[k], src[2 + k])
    every = src[::10]
    assert len(every) == 8 and every.fps == pytest.approx(src.fps / 10)
    assert [f.shape for f in every] == [src.shape] * 8
    np.testing.assert_array_equal(every[-1], src[70])
    twice = src[10:60][::5][1:3]  # a slice of a slice is a slice of the reader
    assert twice.parent is src and list(twice.indices) == [15, 20]
    np.testing.assert_array_equal(twice.read_range(0, 2)[1], src[20])
    assert len(src[5:5]) == 0
    with pytest.raises(InputError, match="forward"):
        src[::-1]
    with pytest.raises(IndexError):
        part[4]
    twin = pickle.loads(pickle.dumps(part))
    np.testing.assert_array_equal(twin[3], src[5])
    part.close()
    assert src.read(0) is not None  # closing a slice leaves its reader open
    src.close()


@pytest.mark.filterwarnings("ignore::FutureWarning")  # trackpy's own pandas deprecations
@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_trackpy_batch_takes_a_slice():
    tp = pytest.importorskip("trackpy")
    frames, _, _ = _frames(n=4)
    src = ArrayFrames(frames, fps=100.0)
    found = tp.batch(src[0:3], 9, processes=1)
    assert sorted(set(found["frame"])) == [0, 1, 2]
    assert len(found) > 30  # ~40 disks a frame


def test_array_frames_checks_its_input():
    frames, times, _ = _frames(n=3)
    with pytest.raises(InputError, match="T, H, W"):
        ArrayFrames(frames[0])
    with pytest.raises(InputError, match="uint8 or uint16"):
        ArrayFrames(frames.astype(np.float32))
    with pytest.raises(InputError, match="3 frames"):
        ArrayFrames(frames, times=times[:2])
    with pytest.raises(InputError, match="positive"):
        ArrayFrames(frames, fps=-1)
    src = ArrayFrames(frames.astype(np.uint16) * 16, times=times)
    assert src.bit_depth == 12 and src.fps == pytest.approx(100.0)
    assert ArrayFrames(frames).meta["timing"].startswith("no fps")


def test_piv_video_gives_cm_per_s_when_the_scale_is_known():
    frames, times, vel = _frames()
    px = granpiv.piv_video(ArrayFrames(frames, times=times), {"pipeline": {"jobs": 1}})
    cm = granpiv.piv_video(
        ArrayFrames(frames, times=times, px_per_cm=PX_PER_CM), {"pipeline": {"jobs": 1}}
    )
    assert px.units == "px/s" and px.px_per_cm is None
    assert cm.units == "cm/s" and cm.px_per_cm == PX_PER_CM
    np.testing.assert_allclose(cm.u, px.u / PX_PER_CM, rtol=1e-6, equal_nan=True)
    np.testing.assert_allclose(cm.x, px.x / PX_PER_CM)
    # the scale from the config wins; a plain array and a partial config are enough
    cfg = granpiv.piv_video(frames, {"scale": {"px_per_cm": 25.0, "fps": 100.0}})
    np.testing.assert_allclose(np.nanmedian(cfg.u), vel[0] / 25.0, rtol=0.03)
    np.testing.assert_allclose(np.nanmedian(cfg.v), vel[1] / 25.0, rtol=0.03)


def test_piv_video_on_a_path_and_on_a_pims_reader(tmp_path):
    import cv2

    frames, _, _ = _frames(n=4)
    for i, f in enumerate(frames):
        assert cv2.imwrite(str(tmp_path / f"f_{i}.png"), f)
    from_path = granpiv.piv_video(str(tmp_path), {"scale": {"fps": 100.0}})
    pims = pytest.importorskip("pims")
    reader = pims.ImageSequence(str(tmp_path / "*.png"))
    from_reader = granpiv.piv_video(from_pims(reader, fps=100.0))
    np.testing.assert_allclose(from_path.u, from_reader.u, equal_nan=True)
    assert from_path.units == "px/s"


def test_inverted_frames_give_the_same_fields():
    frames, times, _ = _frames(n=5)
    a = granpiv.piv_video(ArrayFrames(frames, times=times))
    b = granpiv.piv_video(ArrayFrames(255 - frames, times=times), {"binarize": {"invert": True}})
    np.testing.assert_array_equal(a.mass, b.mass)
    np.testing.assert_allclose(a.u, b.u, equal_nan=True)


def test_analyze_video_takes_a_partial_config(tmp_path):
    from tests.helpers.toy import make_toy

    toy = make_toy(cols=5, front_speed=60.0, n_frames=24)
    src = ArrayFrames(toy.frames, times=toy.times, px_per_cm=toy.px_per_cm)
    s = granpiv.analyze_video(src, out=tmp_path / "a.h5", config={"pipeline": {"jobs": 1}})
    assert s["v0_cm_s"] == pytest.approx(40.0, rel=0.05)  # the toy's clusters: 40 cm/s
    assert isinstance(s["warnings"], list)


def test_readme_python_example_runs(tmp_path, monkeypatch):
    text = (REPO / "README.md").read_text(encoding="utf-8")
    m = re.search(r"## Python\n.*?```python\n(.*?)```", text, re.S)
    assert m, "README.md has no Python section with a python block"
    (tmp_path / "sample_frames").symlink_to(SAMPLE)
    monkeypatch.chdir(tmp_path)
    out = subprocess.run(
        [sys.executable, "-c", m.group(1)], capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr
    assert "cm/s" in out.stdout and (tmp_path / "sample_api.h5").exists()


def test_numba_cache_is_a_user_folder_not_the_package(tmp_path):
    """README's first line used to leave numba's cache in site-packages/granpiv (issue 10)."""
    code = "import os, granpiv; print(os.environ['NUMBA_CACHE_DIR'])"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    got = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert got.stdout.strip() == str(tmp_path / "cache" / "granpiv" / "numba")
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "mine")  # the user's own setting is kept
    got = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert got.stdout.strip() == str(tmp_path / "mine")
    # a kernel compiled with cache=True lands there, not beside granpiv's sources
    run = (
        "import numpy as np, granpiv; from granpiv.io._kernels import unpack_p10; "
        "out = np.zeros(4, np.uint16); unpack_p10(np.arange(5, dtype=np.uint8), out)"
    )
    env.pop("NUMBA_CACHE_DIR")
    subprocess.run([sys.executable, "-c", run], env=env, check=True, timeout=300)
    cached = list((tmp_path / "cache" / "granpiv" / "numba").rglob("*.nbi"))
    assert cached
    pkg = Path(granpiv.__file__).parent
    assert not [p for p in cached if pkg in p.parents]


def _run_python(code: str) -> list[str]:
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True
    )
    return out.stdout.split()


def test_kernels_load_without_scipy_linalg_and_linear_algebra_still_works():
    """numba's target imports scipy.linalg (0.25-0.5 s of start-up) only to choose BLAS for
    np.correlate/np.convolve: granpiv's kernels load it with that check answering "no"
    (granpiv/_numba.py); jitted np.dot still gets BLAS, and np.correlate numba's own loop,
    both with the right values."""
    code = (
        "import sys, numpy as np\n"
        "from granpiv.io._kernels import unpack_p10\n"
        "out = np.zeros(4, np.uint16); unpack_p10(np.array([1, 2, 3, 4, 5], np.uint8), out)\n"
        "print(out.tolist() == [4, 32, 193, 5], 'scipy.linalg' in sys.modules)\n"
        "import numba\n"
        "from numba.np import arraymath\n"
        "dot = numba.njit(lambda a, b: np.dot(a, b))\n"
        "cor = numba.njit(lambda a, b: np.correlate(a, b))\n"
        "a, b = np.arange(5.0), np.array([1.0, -2.0, 0.5])\n"
        "print(dot(a, a) == 30.0, np.array_equal(cor(a, b), np.correlate(a, b)),\n"
        "      'scipy.linalg' in sys.modules, arraymath._HAVE_BLAS)\n"
    )
    assert _run_python(code) == ["True", "False", "True", "True", "True", "False"]
    # scipy's BLAS imported first (a user's notebook): nothing is hidden from numba
    first = "import scipy.linalg.cython_blas\n" + code
    assert _run_python(first) == ["True", "True", "True", "True", "True", "True"]
