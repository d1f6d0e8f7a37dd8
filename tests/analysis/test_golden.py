"""Regression: ``granpiv analyze sample_frames/`` gives the numbers stored in the golden file.

``tests/data/sample_golden.npz`` holds every result dataset and attribute of an analysis of
``sample_frames/`` with the default configuration, made before the stages redesign (issue 12).
The large PIV fields (``/piv/u``, ``v``, ``mass``, ``weight``, ``valid``, ``peak_ratio``) and
the montage's packed frames are kept as a SHA-256 of their bytes plus their finite sums; every
other dataset is kept whole.  Layout additions are allowed (new groups, datasets, attributes);
a missing or changed one fails.

When a change is *meant* to change the numbers (e.g. a more accurate PIV), regenerate with one
command from the repository root and name the change in the commit::

    python tests/analysis/test_golden.py --write
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
GOLDEN = REPO / "tests" / "data" / "sample_golden.npz"
SAMPLE = REPO / "sample_frames"

#: relative tolerance of the comparison: the issue's "1e-9 relative"; equal_nan
GOLDEN_RTOL = 1e-9
#: stored as a hash and finite sums only (the fields are ~1 MB together)
HASHED = {
    "piv/u",
    "piv/v",
    "piv/mass",
    "piv/weight",
    "piv/valid",
    "piv/peak_ratio",
    "montage/binary_packed",
}
#: root attributes that differ from run to run (time, paths, version) or are checked elsewhere
VOLATILE_ROOT = {
    "created",
    "finished",
    "started_utc",
    "finished_utc",
    "pid",
    "vcs_revision",
    "host",
    "command",
    "input",
    "fingerprint",
    "granpiv_version",
}


def _plain(value):
    """An attribute value as JSON-able plain Python (floats exact through repr; an HDF5
    object reference, as in the dimension scales' bookkeeping, as a placeholder)."""
    import h5py

    if isinstance(value, h5py.Reference):
        return "<reference>"
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def extract(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """``(arrays, meta)`` of a result file: datasets by path; attributes per group as JSON."""
    import h5py

    arrays: dict[str, np.ndarray] = {}
    meta: dict = {"attrs": {}, "hashes": {}, "shapes": {}}
    with h5py.File(path, "r") as f:
        meta["attrs"]["/"] = {k: _plain(v) for k, v in f.attrs.items() if k not in VOLATILE_ROOT}
        meta["attrs"]["/"]["config_effective"] = json.loads(f.attrs["config_effective"])

        def visit(name, obj):
            meta["attrs"][name] = {k: _plain(v) for k, v in obj.attrs.items()}
            if not isinstance(obj, h5py.Dataset):
                return
            data = obj[()]
            meta["shapes"][name] = [list(data.shape), str(data.dtype)]
            if name in HASHED:
                meta["hashes"][name] = hashlib.sha256(
                    np.ascontiguousarray(data).tobytes()
                ).hexdigest()
                fin = data[np.isfinite(data)] if data.dtype.kind == "f" else data
                arrays[f"sum:{name}"] = np.asarray(fin.sum(dtype=np.float64))
            else:
                # (through a list: no h5py dtype metadata, which npz cannot store)
                arrays[name] = np.array(data.tolist()) if data.dtype.kind == "S" else data

        f.visititems(visit)
    return arrays, meta


def analyze_sample(out: Path) -> Path:
    """``granpiv analyze sample_frames/ --out OUT`` with the default configuration."""
    from granpiv.pipeline import analyze_video, load_config

    cfg, text = load_config()
    analyze_video(str(SAMPLE), out=out, config=cfg, config_text=text)
    return out


def write_golden(path: Path = GOLDEN) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        arrays, meta = extract(analyze_sample(Path(tmp) / "sample.h5"))
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, __meta__=np.array(json.dumps(meta, sort_keys=True)), **arrays)
    print(f"wrote {path} ({path.stat().st_size} bytes, {len(arrays)} arrays)")


def _same(a, b, where: str) -> None:
    """Golden value ``a`` equals ``b`` (numbers to GOLDEN_RTOL; dicts: keys of ``a``)."""
    if isinstance(a, dict):
        assert isinstance(b, dict), where
        missing = set(a) - set(b)
        assert not missing, f"{where}: missing {sorted(missing)}"
        for k in a:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), f"{where}: {a!r} != {b!r}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert np.isclose(a, b, rtol=GOLDEN_RTOL, atol=0, equal_nan=True), f"{where}: {a} != {b}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def compare(golden: Path, result: Path) -> None:
    """Assert that ``result`` holds every dataset and attribute of ``golden``, unchanged."""
    with np.load(golden) as z:
        want = {k: z[k] for k in z.files}
    meta_want = json.loads(str(want.pop("__meta__")))
    got, meta_got = extract(result)
    _same(meta_want["shapes"], meta_got["shapes"], "shapes")
    _same(meta_want["attrs"], meta_got["attrs"], "attrs")
    _same(meta_want["hashes"], meta_got["hashes"], "hashes")
    for name, arr in want.items():
        assert name in got, f"dataset {name} missing"
        if arr.dtype.kind in "fc":
            np.testing.assert_allclose(got[name], arr, rtol=GOLDEN_RTOL, atol=0, err_msg=name)
        else:
            np.testing.assert_array_equal(got[name], arr, err_msg=name)


@pytest.fixture(scope="module")
def sample_result(tmp_path_factory) -> Path:
    return analyze_sample(tmp_path_factory.mktemp("golden") / "sample.h5")


def test_analyze_sample_frames_equals_the_golden_result(sample_result):
    compare(GOLDEN, sample_result)


def test_the_comparison_sees_a_changed_number(sample_result, tmp_path):
    """The check can fail: one E_T value changed by 1e-6 relative is caught."""
    import shutil

    import h5py

    out = tmp_path / "changed.h5"
    shutil.copy(sample_result, out)
    with h5py.File(out, "r+") as f:
        f["energy/E_T"][3] *= 1 + 1e-6
    with pytest.raises(AssertionError, match="energy/E_T"):
        compare(GOLDEN, out)


if __name__ == "__main__":
    if sys.argv[1:] == ["--write"]:
        write_golden()
    else:
        print(__doc__)
        sys.exit(2)
