"""ResultWriter: appended PIV blocks read back exactly, whatever the chunk alignment."""

from __future__ import annotations

import sys

import h5py
import numpy as np
import pytest

from granpiv.errors import InputError
from granpiv.io.results import PAIR_CHUNK, PIV_DATASETS, SERIES, ResultWriter


def _block(rng, k, ny, nx):
    out = {}
    for name, (dtype, _) in PIV_DATASETS.items():
        if dtype == np.bool_:
            out[name] = rng.random((k, ny, nx)) > 0.5
        else:
            a = rng.normal(size=(k, ny, nx)).astype(dtype)
            a[:, 0] = np.nan  # empty windows
            out[name] = a
    out.update({name: rng.random(k) for name in SERIES})
    return out


@pytest.mark.parametrize("deflate", ["default", "zlib"])
@pytest.mark.parametrize("sizes", [(2 * PAIR_CHUNK, 2 * PAIR_CHUNK, 5), (7, PAIR_CHUNK, 40)])
def test_appended_blocks_read_back_exactly(tmp_path, sizes, deflate, monkeypatch):
    """Whole chunks are compressed by granpiv (shuffle + deflate, written directly; ISA-L's
    deflate when installed, else zlib's), the rest by HDF5's filters; a reader sees the same
    numbers either way."""
    if deflate == "zlib":
        monkeypatch.setitem(sys.modules, "isal", None)  # as if isal were not installed
    rng = np.random.default_rng(3)
    ny, nx = 7, 9
    w = ResultWriter(tmp_path / "r.h5", fingerprint="t", resume=False, root_attrs={})
    w.init_piv(np.arange(nx, dtype=float), np.arange(ny, dtype=float))
    blocks = [_block(rng, k, ny, nx) for k in sizes]
    for b in blocks:
        w.append_pairs(b)
    w.close()
    with h5py.File(tmp_path / "r.h5.partial", "r") as f:
        assert f.attrs["pairs_done"] == sum(sizes)
        for name in PIV_DATASETS:
            d = f["piv"][name]
            assert d.compression == "gzip" and d.shuffle
            want = np.concatenate([b[name] for b in blocks])
            np.testing.assert_array_equal(d[:], want)


def test_a_damaged_partial_file_is_started_over_not_resumed(tmp_path):
    """HDF5 is not crash-safe: a run killed while a chunk was rewritten can leave one that no
    longer decompresses. Resuming reads the stored pairs back first and starts over if that
    fails, instead of dying on the first write into the damaged chunk."""
    rng = np.random.default_rng(4)
    ny, nx = 5, 6
    w = ResultWriter(tmp_path / "r.h5", fingerprint="t", resume=False, root_attrs={})
    w.init_piv(np.arange(nx, dtype=float), np.arange(ny, dtype=float))
    w.append_pairs(_block(rng, 5, ny, nx))
    w.close()
    with h5py.File(tmp_path / "r.h5.partial", "r+") as f:
        f["piv/u"].id.write_direct_chunk((0, 0, 0), b"not deflate data")
    again = ResultWriter(tmp_path / "r.h5", fingerprint="t", resume=True, root_attrs={})
    assert again.pairs_done == 0
    again.close()
    intact = ResultWriter(tmp_path / "s.h5", fingerprint="t", resume=False, root_attrs={})
    intact.init_piv(np.arange(nx, dtype=float), np.arange(ny, dtype=float))
    intact.append_pairs(_block(rng, 5, ny, nx))
    intact.close()
    resumed = ResultWriter(tmp_path / "s.h5", fingerprint="t", resume=True, root_attrs={})
    assert resumed.pairs_done == 5
    resumed.close()


def test_shuffle_kernel_orders_bytes_as_hdf5s_filter():
    """The byte shuffle of whole chunks (4-byte elements in a kernel, others in NumPy) puts
    byte k of every element together, as HDF5's shuffle filter does."""
    from granpiv.io.results import _shuffled

    rng = np.random.default_rng(5)
    for dtype in (np.float32, np.float64, np.bool_):
        a = rng.normal(size=(3, 5, 7)).astype(dtype)
        size = a.dtype.itemsize
        want = np.stack([a.reshape(-1).view(np.uint8)[k::size] for k in range(size)])
        np.testing.assert_array_equal(_shuffled(a), want.reshape(-1))


def test_a_partial_whose_input_was_never_hashed_is_started_over(tmp_path):
    """A new run hashes its input while it stores pairs (ResultWriter made with PENDING): a
    .partial killed before the hash was set cannot show its input is the same, so --resume
    starts over instead of continuing it; once set, it resumes as usual, and a writer whose
    hash was never set refuses to finalize."""
    from granpiv.io.results import PENDING

    rng = np.random.default_rng(5)
    ny, nx = 4, 5
    out = tmp_path / "r.h5"

    def started(resume, sha):
        w = ResultWriter(out, fingerprint="t", resume=resume, input_sha256=sha, root_attrs={})
        if "piv" not in w.file:
            w.init_piv(np.arange(nx, dtype=float), np.arange(ny, dtype=float))
        w.append_pairs(_block(rng, 3, ny, nx))
        return w

    w = started(False, PENDING)
    with pytest.raises(RuntimeError, match="hash was never set"):
        w.finalize()
    w.close()
    w = started(True, "abc")  # the killed run's pairs are not kept: its input is unknown
    assert w.resumed_from == 0 and w.pairs_done == 3
    w.set_input_sha256("abc")
    w.close()
    w = started(True, "abc")  # hashed: resumed
    assert w.resumed_from == 3 and w.pairs_done == 6
    w.close()
    from concurrent.futures import Future

    later, fut = tmp_path / "later.h5", Future()
    w = ResultWriter(later, fingerprint="t", input_sha256=PENDING, root_attrs={})
    w.init_piv(np.arange(nx, dtype=float), np.arange(ny, dtype=float))
    w.hash_later(fut)
    w.append_pairs(_block(rng, 3, ny, nx))  # not done yet: still pending
    assert w.file.attrs["input_sha256"] == PENDING
    fut.set_result("d1g")
    w.append_pairs(_block(rng, 3, ny, nx))  # stored with this block
    assert w.file.attrs["input_sha256"] == "d1g"
    w.finalize()
    with pytest.raises(InputError, match="input changed"):  # and checked
        ResultWriter(out, fingerprint="t", resume=True, input_sha256="abd", root_attrs={})


def test_a_resumed_writer_appends_to_its_own_file(tmp_path):
    """The datasets a writer looked up are its open file's: a writer that resumes the
    .partial appends after the pairs of the first, and every pair reads back."""
    rng = np.random.default_rng(8)
    ny, nx = 5, 6
    first = [_block(rng, PAIR_CHUNK, ny, nx) for _ in range(2)]
    w = ResultWriter(tmp_path / "r.h5", fingerprint="t", resume=False, root_attrs={})
    w.init_piv(np.arange(nx, dtype=float), np.arange(ny, dtype=float))
    for b in first:
        w.append_pairs(b)
    w.close()
    w = ResultWriter(tmp_path / "r.h5", fingerprint="t", resume=True, root_attrs={})
    assert w.resumed_from == 2 * PAIR_CHUNK
    w.init_piv(np.arange(nx, dtype=float), np.arange(ny, dtype=float))
    more = [_block(rng, PAIR_CHUNK, ny, nx), _block(rng, 3, ny, nx)]
    for b in more:
        w.append_pairs(b)
    w.close()
    with h5py.File(tmp_path / "r.h5.partial", "r") as f:
        assert f.attrs["pairs_done"] == 3 * PAIR_CHUNK + 3
        for name in [*PIV_DATASETS, *SERIES]:
            want = np.concatenate([b[name] for b in first + more])
            np.testing.assert_array_equal(f["piv"][name][:], want)


def test_datasets_of_another_layout_go_through_hdf5s_filters(tmp_path):
    """A /piv dataset this writer did not make (no byte shuffle, as a file of another version
    might have) is appended through h5py: its chunks are not written pre-shuffled."""
    rng = np.random.default_rng(9)
    ny, nx = 4, 5
    w = ResultWriter(tmp_path / "r.h5", fingerprint="t", resume=False, root_attrs={})
    w.init_piv(np.arange(nx, dtype=float), np.arange(ny, dtype=float))
    g = w.file["piv"]
    for name in ("u", "valid"):
        dtype = PIV_DATASETS[name][0]
        del g[name]
        g.create_dataset(name, shape=(0, ny, nx), maxshape=(None, ny, nx), dtype=dtype,
                         chunks=(PAIR_CHUNK, ny, nx), compression="gzip")  # fmt: skip
    blocks = [_block(rng, PAIR_CHUNK, ny, nx) for _ in range(3)]
    for b in blocks:
        w.append_pairs(b)
    w.close()
    with h5py.File(tmp_path / "r.h5.partial", "r") as f:
        assert not f["piv"]["u"].shuffle and f["piv"]["v"].shuffle
        for name in PIV_DATASETS:
            want = np.concatenate([b[name] for b in blocks])
            np.testing.assert_array_equal(f["piv"][name][:], want)
