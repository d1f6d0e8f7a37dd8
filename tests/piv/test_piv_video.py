"""piv_video: streaming in chunks, in processes, with each pair's own time step."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.errors import ConfigError, InputError
from granpiv.io import ArrayFrames
from granpiv.piv import piv_pair
from granpiv.piv.video import PIV_SCHEMA, iter_piv_video, piv_video, start_piv_video
from tests.helpers.scenes import random_disks, render

VEL = np.array([180.0, -75.0])  # px/s, x right / y up
TOL = 0.03  # relative error of the median velocity


class MemorySource(ArrayFrames):
    """granpiv's in-memory source, counting what is read."""

    def __init__(self, frames, times):
        super().__init__(frames, times=times)
        self.reads: list[int] = []

    def _read(self, i):
        self.reads.append(i)
        return super()._read(i)


@pytest.fixture(scope="module")
def video():
    rng = np.random.default_rng(21)
    h, w = 128, 160
    pts = random_disks(rng, 90, (h + 80, w + 80)) - 40.0
    dts = np.tile([0.010, 0.016, 0.012], 4)[:9]  # uneven frame intervals
    times = np.r_[0.0, np.cumsum(dts)]
    frames = np.stack(
        [np.round(220 * render(pts + VEL * t, 10.0, (h, w)) + 20).astype(np.uint8) for t in times]
    )
    return MemorySource(frames, times)


def test_velocities_use_each_pairs_time_step(video):
    run = piv_video(video, {"pipeline": {"jobs": 1, "chunk_pairs": 3}})
    assert run.u.shape[0] == len(video) - 1
    np.testing.assert_allclose(run.dt, np.diff(video.times))
    np.testing.assert_allclose(run.time, 0.5 * (video.times[1:] + video.times[:-1]))
    med_u = np.nanmedian(run.u[:, 1:-1, 1:-1], axis=(1, 2))
    med_v = np.nanmedian(run.v[:, 1:-1, 1:-1], axis=(1, 2))
    np.testing.assert_allclose(med_u, VEL[0], rtol=TOL)
    np.testing.assert_allclose(med_v, VEL[1], rtol=TOL)
    # frames are read one at a time as the chunks need them (a chunk's last frame is the next
    # chunk's first), never as a whole video: memory does not grow with its length
    n = len(video)
    piv_reads = video.reads[-(n + (n - 2) // 3) :]  # after the level's sampled frames
    counts = np.bincount(piv_reads, minlength=n)
    assert counts.min() == 1 and counts.max() == 2
    assert all(counts[a] == 2 for a in (3, 6))  # only the frames shared by two chunks


def test_memory_source_is_read_under_a_lock_by_two_threads(video):
    """In-memory sources cannot be reopened: both threads share them under a lock."""
    assert video.reopen() is None
    one = piv_video(video, {"pipeline": {"jobs": 1, "chunk_pairs": 2}})
    two = piv_video(video, {"pipeline": {"jobs": 2, "chunk_pairs": 2}})
    np.testing.assert_array_equal(one.u, two.u)


def test_threads_give_the_same_result_as_one(video):
    one = piv_video(video, {"pipeline": {"jobs": 1, "chunk_pairs": 2}})
    two = piv_video(video, {"pipeline": {"jobs": 2, "chunk_pairs": 2}})
    np.testing.assert_array_equal(one.valid, two.valid)
    np.testing.assert_allclose(one.u, two.u, equal_nan=True)
    np.testing.assert_allclose(one.v, two.v, equal_nan=True)


def test_stream_matches_piv_pair_at_the_video_level(video):
    it = iter_piv_video(video, {"pipeline": {"jobs": 1}, "run": {"start": 2, "stop": 5}})
    got = list(it)
    assert [g[0] for g in got] == [2, 3]
    level = 0.5 * (20 + 240)  # roughly: the fields must agree where both see mass
    f = piv_pair(
        video.read(2),
        video.read(3),
        window=PIV_SCHEMA["piv"]["window"],
        step=PIV_SCHEMA["piv"]["step"],
        binarize_options={"method": "fixed", "threshold": level},
    )
    m = (f.mass > 0) & (got[0][3].mass > 0)
    assert np.nanmedian(np.abs(got[0][3].u[m] - f.u[m])) < 0.05


def test_config_errors_are_one_line(video):
    with pytest.raises(ConfigError, match="did you mean"):
        piv_video(video, {"piv": {"windw": 16}})
    with pytest.raises(ConfigError, match="window"):
        piv_video(video, {"piv": {"window": 2}})
    with pytest.raises(ConfigError, match="fewer than 2"):
        piv_video(video, {"run": {"start": 5, "stop": 6}})
    with pytest.raises(InputError, match="increasing"):
        list(iter_piv_video(video, times=np.r_[0.0, 0.02, 0.01, np.arange(3, len(video))]))
    with pytest.raises(InputError, match="increasing"):
        piv_video(ArrayFrames(video.frames[:3], times=[0.0, 0.02, 0.01]))


class CountingSource(MemorySource):
    """A reopenable in-memory source that counts how often it is opened."""

    opened = 0

    def __init__(self, frames, times, per_chunk=False):
        super().__init__(frames, times)
        type(self).opened += 1
        self.reopen_per_chunk = per_chunk
        self._reopen_args = ((frames, times), {"per_chunk": per_chunk})


@pytest.mark.parametrize("per_chunk", [False, True])
def test_readers_are_opened_once_a_thread_unless_they_map_the_file(video, per_chunk):
    """Reopening a video file re-indexes it (once per thread); a memory-mapped reader is
    reopened per chunk so its pages do not add up (once per chunk)."""
    src = CountingSource(video.frames, video.times, per_chunk)
    CountingSource.opened = 0
    run = piv_video(src, {"pipeline": {"jobs": 2, "chunk_pairs": 2}})
    n_chunks = -(-(len(video) - 1) // 2)
    if per_chunk:
        assert CountingSource.opened == n_chunks
    else:
        assert 1 <= CountingSource.opened <= 2
    np.testing.assert_array_equal(run.u, piv_video(video, {"pipeline": {"chunk_pairs": 2}}).u)


def test_skip_pairs_must_be_whole_chunks(video):
    with pytest.raises(InputError, match="skip_pairs"):
        list(iter_piv_video(video, {"pipeline": {"chunk_pairs": 3}}, skip_pairs=2))
    got = [i for i, *_ in iter_piv_video(video, {"pipeline": {"chunk_pairs": 3}}, skip_pairs=3)]
    assert got == list(range(3, len(video) - 1))


def test_opencv_threads_are_restored_after_overlapping_streams(video):
    import cv2

    before = cv2.getNumThreads()
    first = iter_piv_video(video, {"pipeline": {"jobs": 1, "chunk_pairs": 2}})
    second = iter_piv_video(video, {"pipeline": {"jobs": 1, "chunk_pairs": 2}})
    next(first)
    next(second)
    assert cv2.getNumThreads() == 1  # while streams run
    list(first)
    assert cv2.getNumThreads() == 1  # the second still runs
    list(second)
    assert cv2.getNumThreads() == before


def test_threads_and_blocks_are_analyzes_pipeline_keys_and_the_old_names_are_refused(video):
    """One name for one setting (issue 12): [pipeline] jobs/chunk_pairs, as in analyze."""
    from granpiv.pipeline import load_config

    cfg = {k: v for k, v in load_config()[0].items() if k in ("piv", "binarize", "roi")}
    cfg["pipeline"] = {"jobs": 1, "chunk_pairs": 2}
    run = piv_video(video, cfg)
    assert run.u.shape[0] == len(video) - 1
    with pytest.raises(ConfigError, match=r"'run\.workers'.*'pipeline\.jobs'"):
        piv_video(video, {"run": {"workers": 1}})


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_started_stream_gives_the_lazy_streams_pairs(video, jobs):
    """start_piv_video (threads at work before it is iterated) = iter_piv_video, pair by pair."""
    import threading

    cfg = {"pipeline": {"jobs": jobs, "chunk_pairs": 2}}
    lazy = list(iter_piv_video(video, cfg))
    started = start_piv_video(video, cfg)
    started.wait_first_pair()
    got = list(started)
    started.close()
    assert [g[0] for g in got] == [g[0] for g in lazy]
    for (_, t1, dt1, f1), (_, t2, dt2, f2) in zip(got, lazy, strict=True):
        assert (t1, dt1) == (t2, dt2)
        np.testing.assert_array_equal(f1.u, f2.u)
        np.testing.assert_array_equal(f1.v, f2.v)
        np.testing.assert_array_equal(f1.valid, f2.valid)
    # closed without being iterated: its threads stop too
    unused = start_piv_video(video, cfg)
    unused.close()
    assert not [t for t in threading.enumerate() if t.name.startswith("granpiv-piv")]


def _lent(monkeypatch):
    """Count the frames :class:`granpiv.piv.video._Lender` prepared on an idle core."""
    from granpiv.piv import video as video_module

    lent = []
    lend = video_module._Lender.__call__

    def counted(self, fn, *args):
        fut = lend(self, fn, *args)
        lent.append(fut is not None)
        return fut

    monkeypatch.setattr(video_module._Lender, "__call__", counted)
    return lent


@pytest.mark.parametrize("chunk", [9, 6])
def test_idle_cores_prepare_the_next_frames_with_the_same_fields(video, monkeypatch, chunk):
    """A stream with fewer running chunks than threads (one chunk on 2 threads; the last of
    2 uneven chunks) prepares each chunk's next frame on the idle core while it fits a pair:
    bit for bit the fields of one thread."""
    import threading

    fields = ("u", "v", "valid", "mass", "weight", "peak_ratio")
    one = piv_video(video, {"pipeline": {"jobs": 1, "chunk_pairs": chunk}})
    lent = _lent(monkeypatch)
    two = piv_video(video, {"pipeline": {"jobs": 2, "chunk_pairs": chunk}})
    if chunk == 9:  # one chunk on 2 threads: every next frame on the idle core
        assert sum(lent) == 8
    else:  # 6 + 3 pairs: each asks for its next frames; lent once the other chunk has ended
        assert len(lent) == 5 + 2
    for name in fields:
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name), err_msg=name)
    assert not [t for t in threading.enumerate() if t.name.startswith("granpiv-prep")]


def test_a_frame_that_fails_on_an_idle_core_fails_the_stream_as_on_one_thread(video, monkeypatch):
    """A read error in a frame prepared ahead reaches the caller as the same one-line error,
    and the stream's threads stop."""
    import threading

    class Broken(MemorySource):
        def _read(self, i):
            if i == 6 and self.reads[-1:] == [5]:  # the stream's read (not the level's)
                raise InputError("frame 6 of the file is truncated")
            return super()._read(i)

    src = Broken(video.frames, video.times)
    lent = _lent(monkeypatch)
    for jobs in (1, 2):
        with pytest.raises(InputError, match="frame 6 of the file is truncated"):
            piv_video(src, {"pipeline": {"jobs": jobs, "chunk_pairs": 9}})
    assert any(lent)
    names = [t.name for t in threading.enumerate()]
    assert not [n for n in names if n.startswith(("granpiv-piv", "granpiv-prep"))]


def test_a_lender_whose_pool_takes_no_more_work_lends_nothing():
    """After its pool has shut down (as at the interpreter's end) a lender returns None, so
    the chunk prepares the frame itself, and the core is counted idle again."""
    from granpiv.piv.video import _Lender

    lend = _Lender(2)
    lend.busy(1)  # one chunk running: one core idle
    assert lend(lambda: 7).result() == 7
    assert lend.idle == 1
    lend.close()
    assert lend(lambda: 7) is None
    assert lend.idle == 1
