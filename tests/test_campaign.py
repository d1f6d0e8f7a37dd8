"""``granpiv batch`` and ``granpiv ensemble`` on small synthetic campaigns.

The videos are toy collisions (tests/analysis/toy.py) rendered with granpiv.synth: a .cine,
a PNG folder and a broken file make the mixed campaign of the issue.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from granpiv.cli import main
from tests.helpers.campaign import PX_PER_CM, write_broken, write_toy_cine, write_toy_pngs

REPO = Path(__file__).resolve().parents[1]
ROW_KEYS = (
    "label, path, status, error, t0, E0, t_jam, sigma_exponent, sigma_exponent_lo, "
    "sigma_exponent_hi, gamma, gamma_lo, gamma_hi, phi0, a_cm, v0_cm_s, n_pairs, warnings, "
    "seconds, input_sha256"
).split(", ")
#: root attributes that name the run, not the numbers (who, when, how it was started)
RUN_ATTRS = {
    "host", "pid", "started_utc", "finished_utc", "created", "finished", "command",
    "resumed_from_pairs", "campaign_key", "campaign_label", "vcs_revision",
}  # fmt: skip


def assert_same_numbers(p1: Path, p2: Path) -> None:
    """Every dataset and attribute of two result files equal, bit for bit (NaN = NaN),
    except the root attributes naming the run (RUN_ATTRS)."""
    with h5py.File(p1, "r") as a, h5py.File(p2, "r") as b:
        names_a, names_b = [], []
        a.visit(names_a.append)
        b.visit(names_b.append)
        assert sorted(names_a) == sorted(names_b)
        for n in names_a:
            oa, ob = a[n], b[n]
            if isinstance(oa, h5py.Dataset):
                x, y = oa[()], ob[()]
                if np.asarray(x).dtype.kind == "f":
                    assert np.array_equal(x, y, equal_nan=True), n
                else:
                    assert np.array_equal(x, y), n
            assert set(oa.attrs) == set(ob.attrs), n
            for k in set(oa.attrs) - DIMENSION_ATTRS:  # these hold references into their file
                _same_attr(oa.attrs[k], ob.attrs[k], f"{n}@{k}")
        assert set(a.attrs) - RUN_ATTRS == set(b.attrs) - RUN_ATTRS
        for k in set(a.attrs) - RUN_ATTRS:
            _same_attr(a.attrs[k], b.attrs[k], f"/@{k}")


#: HDF5 dimension-scale bookkeeping (object references, unequal across files by nature)
DIMENSION_ATTRS = {"DIMENSION_LIST", "REFERENCE_LIST"}


def _same_attr(x, y, where):
    xa, ya = np.asarray(x), np.asarray(y)
    if xa.dtype.kind == "f":
        assert np.array_equal(xa, ya, equal_nan=True), where
    else:
        assert np.array_equal(xa, ya), where


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("campaign_in")
    write_toy_cine(d / "a.cine", seed=7)
    write_toy_pngs(d / "b_pngs", seed=8)
    write_broken(d / "broken.cine")
    return d


@pytest.fixture(scope="module")
def serial(inputs, tmp_path_factory):
    """The mixed campaign run once, serially, with plots (short form)."""
    out = tmp_path_factory.mktemp("campaign") / "out"
    rc = main(["batch", str(inputs), "--px-per-cm", str(PX_PER_CM), "--out", str(out)])
    return rc, out


def _rows(out: Path) -> dict:
    data = json.loads((out / "summary.json").read_text())
    return {r["label"]: r for r in data["videos"]}


def test_mixed_campaign_results_rows_and_exit_status(serial, inputs, tmp_path):
    rc, out = serial
    assert rc == 1  # one video failed
    rows = _rows(out)
    assert set(rows) == {"a", "b_pngs", "broken"}
    for lab in ("a", "b_pngs"):
        r = rows[lab]
        assert r["status"] == "ok" and r["error"] == ""
        assert set(ROW_KEYS) <= set(r)
        assert (out / f"{lab}.result.h5").is_file()
        assert r["n_pairs"] == 29 and r["t_jam"] > 0 and r["E0"] > 0
        assert r["sigma_exponent_lo"] < r["sigma_exponent"] < r["sigma_exponent_hi"]
        assert r["gamma_lo"] < r["gamma"] < r["gamma_hi"]
        assert len(r["input_sha256"]) == 64
        assert (out / f"{lab}.plots" / "energy_log.png").stat().st_size > 1000
    bad = rows["broken"]
    assert bad["status"] == "failed" and "truncated" in bad["error"]
    assert bad["path"].endswith("broken.cine") and bad["t0"] is None
    assert not (out / "broken.result.h5").exists()
    with open(out / "summary.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert [r["label"] for r in table] == ["a", "b_pngs", "broken"]
    assert set(ROW_KEYS) <= set(table[0])
    assert float(table[0]["t_jam"]) == rows["a"]["t_jam"]  # csv keeps every digit
    # the folder's hash is the shared convention's (sorted names and contents)
    from granpiv.io.provenance import input_sha256

    assert rows["b_pngs"]["input_sha256"] == input_sha256(inputs / "b_pngs")


def test_result_is_the_file_granpiv_analyze_writes(serial, inputs, tmp_path, capsys):
    _, out = serial
    ref = tmp_path / "a.result.h5"
    rc = main(["analyze", str(inputs / "a.cine"), "--px-per-cm", str(PX_PER_CM),
               "--out", str(ref)])  # fmt: skip
    assert rc == 0
    assert_same_numbers(ref, out / "a.result.h5")
    capsys.readouterr()
    assert main(["report", str(out / "a.result.h5"), "--json"]) == 0
    prov = json.loads(capsys.readouterr().out)["details"]["provenance"]
    assert prov["input_sha256"] == _rows(out)["a"]["input_sha256"]
    assert prov["started_utc"].endswith("+00:00") and prov["finished_utc"].endswith("+00:00")
    assert prov["binarize_level"] > 0 and prov["pid"] > 0 and prov["host"]
    assert prov["camera_model"]  # the cine writer's camera name


def test_rerun_skips_and_changes_nothing(serial, inputs, capsys):
    _, out = serial
    before = {p.name: p.stat().st_mtime_ns for p in out.glob("*.result.h5")}
    rc = main(["batch", str(inputs), "--px-per-cm", str(PX_PER_CM), "--out", str(out)])
    assert rc == 1
    rows = _rows(out)
    assert rows["a"]["action"] == "skipped" and rows["b_pngs"]["action"] == "skipped"
    assert rows["broken"]["status"] == "failed"  # retried, failed again
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.result.h5")} == before
    assert "2 reused" in capsys.readouterr().out


def test_rerun_completes_plots_a_kill_left_unfinished(serial, inputs, tmp_path):
    """A batch killed while it wrote a video's plots left some missing (seen with
    SIGKILL); the rerun reuses the result and writes only the missing plots."""
    from granpiv.campaign.runner import PLOTS_COMPLETE

    _, out = serial
    work = tmp_path / "out"
    shutil.copytree(out, work)
    pd = work / "a.plots"
    names = sorted(p.name for p in pd.glob("*.png"))
    assert (pd / PLOTS_COMPLETE).exists() and "montage.png" in names
    (pd / "montage.png").unlink()
    (pd / PLOTS_COMPLETE).unlink()  # the state a kill between two plots leaves
    kept = {p.name: p.stat().st_ino for p in pd.glob("*.png")}
    assert main(["batch", str(inputs), "--px-per-cm", str(PX_PER_CM), "--out", str(work)]) == 1
    assert _rows(work)["a"]["action"] == "skipped"
    assert sorted(p.name for p in pd.glob("*.png")) == names
    assert {n: (pd / n).stat().st_ino for n in kept} == kept  # none replaced
    assert (pd / PLOTS_COMPLETE).exists()
    assert 'href="a.plots/montage.png"' in (work / "index.html").read_text()


def test_other_settings_are_not_reused_and_need_overwrite(serial, inputs, tmp_path):
    _, out = serial
    work = tmp_path / "out"
    shutil.copytree(out, work)
    cfg = tmp_path / "other.toml"
    cfg.write_text("[jamming]\nvelocity_fraction = 0.4\n")
    args = ["batch", str(inputs / "a.cine"), "-c", str(cfg), "--px-per-cm", "12.5",
            "--out", str(work), "--no-plots"]  # fmt: skip
    assert main(args) == 1
    row = _rows(work)["a"]
    assert row["status"] == "failed" and "--overwrite" in row["error"]
    assert_same_numbers(out / "a.result.h5", work / "a.result.h5")  # kept
    assert main([*args, "--overwrite"]) == 0
    with h5py.File(work / "a.result.h5", "r") as f:
        assert json.loads(f.attrs["config_effective"])["jamming"]["velocity_fraction"] == 0.4


def test_jobs_2_gives_identical_numbers(serial, inputs, tmp_path):
    _, out = serial
    par = tmp_path / "par"
    rc = main(["batch", str(inputs), "--px-per-cm", str(PX_PER_CM), "--out", str(par),
               "--jobs", "2", "--no-plots"])  # fmt: skip
    assert rc == 1
    for lab in ("a", "b_pngs"):
        assert_same_numbers(out / f"{lab}.result.h5", par / f"{lab}.result.h5")
    assert _rows(par)["broken"]["status"] == "failed"


def test_dask_local_cluster_gives_identical_numbers(serial, inputs, tmp_path):
    pytest.importorskip("distributed", reason="Dask is the optional 'dask' extra")
    _, out = serial
    dk = tmp_path / "dask"
    rc = main(["batch", str(inputs), "--px-per-cm", str(PX_PER_CM), "--out", str(dk),
               "--scheduler", "local", "--no-plots"])  # fmt: skip
    assert rc == 1
    rows = _rows(dk)
    for lab in ("a", "b_pngs"):
        assert rows[lab]["status"] == "ok"
        assert rows[lab]["host"]  # the worker's
        assert_same_numbers(out / f"{lab}.result.h5", dk / f"{lab}.result.h5")
    assert rows["broken"]["status"] == "failed"


def _busy(seconds: float) -> int:
    """Pure-Python work (what the worker's statistical profiler would sample)."""
    t, n = time.perf_counter(), 0
    while time.perf_counter() - t < seconds:
        n += 1
    return n


def test_local_cluster_runs_workers_without_profiler_and_malloc_trim():
    """--scheduler local: the worker's stack sampler is off (it cost as much event-loop CPU
    as all the rest on a 1200^2 campaign) and glibc's adaptive mmap threshold is on."""
    pytest.importorskip("distributed", reason="Dask is the optional 'dask' extra")
    import dask
    from distributed import Client

    from granpiv.campaign.runner import local_cluster

    with local_cluster(1) as cluster, Client(cluster) as client:
        assert client.submit(_busy, 1.5, pure=False).result() > 0
        env = client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_"))
        assert set(env.values()) == {None}
        time.sleep(1.2)  # an enabled profiler publishes its samples every second
        assert client.profile()["count"] == 0  # (with it on: ~80 samples, measured)
        ticks = client.run(lambda: dask.config.get("distributed.admin.tick.interval"))
        assert set(ticks.values()) == {"1s"}  # the event loop's 20 ms tick slowed down


def test_an_existing_dask_scheduler_by_address(serial, inputs, tmp_path):
    distributed = pytest.importorskip("distributed", reason="Dask is the optional 'dask' extra")
    _, out = serial
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
        dashboard_address=":0",
    ) as cluster:  # fmt: skip
        addr = cluster.scheduler_address
        assert addr.startswith("tcp://127.0.0.1:")
        rc = main(["batch", str(inputs / "a.cine"), "--px-per-cm", str(PX_PER_CM),
                   "--out", str(tmp_path / "o"), "--scheduler", addr, "--no-plots"])  # fmt: skip
    assert rc == 0
    assert_same_numbers(out / "a.result.h5", tmp_path / "o" / "a.result.h5")


def test_scheduler_without_dask_says_how_to_install(inputs, tmp_path, monkeypatch, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda n, *a: None if n == "distributed" else real(n, *a)
    )
    rc = main(["batch", str(inputs / "a.cine"), "--out", str(tmp_path / "o"),
               "--scheduler", "local"])  # fmt: skip
    assert rc == 1
    assert "pip install 'granpiv[dask]'" in capsys.readouterr().err


def _manifest(tmp_path: Path, body: str) -> Path:
    m = tmp_path / "campaign.toml"
    m.write_text(body)
    return m


def test_manifest_unknown_keys_are_named(tmp_path, capsys):
    m = _manifest(
        tmp_path, '[defaults]\npx_per_cm = 12.5\n[[video]]\npath = "x.cine"\nlable = "a"\n'
    )
    assert main(["batch", str(m), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "video[1].lable" in err and "did you mean 'video[1].label'" in err
    m = _manifest(
        tmp_path, '[[video]]\npath = "x.cine"\n[video.settings.jamming]\nvelocty_fraction = 1\n'
    )
    assert main(["batch", str(m), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "jamming.velocty_fraction" in err and "video 'x'" in err
    m = _manifest(tmp_path, '[[video]]\npath = "x.cine"\nframes = "10-20"\n')
    assert main(["batch", str(m), "--out", str(tmp_path / "o")]) == 1
    assert "frames must be 'A:B'" in capsys.readouterr().err
    m = _manifest(tmp_path, "[defaults]\npx_per_cm = 12.5\n")
    assert main(["batch", str(m), "--out", str(tmp_path / "o")]) == 1
    assert "no [[video]]" in capsys.readouterr().err


def test_manifest_paths_labels_and_settings(inputs, tmp_path):
    from granpiv.campaign import read_manifest

    rel = os.path.relpath(inputs / "a.cine", tmp_path)
    m = _manifest(
        tmp_path,
        f'[defaults]\nconfig = "paper"\npx_per_cm = 12.5\nfps = 100\n'
        f"[defaults.settings.jamming]\nvelocity_fraction = 0.45\n"
        f'[[video]]\npath = "{rel}"\nframes = "0:30"\n'
        f"[video.settings.binarize]\nmin_area = 5\n"
        f'[[video]]\npath = "{rel}"\n',
    )
    jobs = read_manifest(m)
    assert [j.label for j in jobs] == ["a", "a-2"]
    assert jobs[0].path == str((inputs / "a.cine").resolve())
    assert jobs[0].config["jamming"]["velocity_fraction"] == 0.45
    assert jobs[0].config["binarize"]["min_area"] == 5
    assert jobs[1].config["binarize"]["min_area"] == 20  # paper.toml's, no override
    assert jobs[0].frames == "0:30" and jobs[1].frames is None
    assert jobs[0].px_per_cm == 12.5 and jobs[0].fps == 100.0
    assert jobs[0].key("x" * 64) != jobs[1].key("x" * 64)  # other settings, other key


def test_kill_and_rerun_equals_uninterrupted(tmp_path):
    """SIGKILL of the whole batch (its process group) mid-campaign, then a rerun."""
    vids = tmp_path / "in"
    vids.mkdir()
    for s in (3, 4, 5):
        write_toy_cine(vids / f"v{s}.cine", seed=s, n_frames=40)
    body = "[defaults]\npx_per_cm = 12.5\n[defaults.settings.pipeline]\nchunk_pairs = 8\n"
    body += "".join(f'[[video]]\npath = "in/v{s}.cine"\n' for s in (3, 4, 5))
    m = _manifest(tmp_path, body)
    ref = tmp_path / "ref"
    assert main(["batch", str(m), "--out", str(ref), "--no-plots"]) == 0
    out = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    cmd = [sys.executable, "-c", "import sys; from granpiv.cli import main; sys.exit(main())",
           "batch", str(m), "--out", str(out), "--no-plots", "--jobs", "2"]  # fmt: skip
    proc = subprocess.Popen(cmd, env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if list(out.glob("*.result.h5")) or list(out.glob("*.partial")):
            break
        time.sleep(0.05)
    time.sleep(0.3)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_early = len(list(out.glob("*.result.h5"))) < 3
    assert main(["batch", str(m), "--out", str(out), "--no-plots"]) == 0
    for s in (3, 4, 5):
        assert_same_numbers(ref / f"v{s}.result.h5", out / f"v{s}.result.h5")
    assert not list(out.glob("*.partial"))
    a, b = _rows(ref), _rows(out)
    for lab in a:
        for k in ROW_KEYS:
            if k != "seconds":
                assert a[lab][k] == b[lab][k], (lab, k)
    if not killed_early:
        pytest.skip("the batch finished before the kill (machine too fast): rerun checked only")


def test_ensemble_of_identical_videos_has_sd_zero(serial, tmp_path, capsys):
    _, out = serial
    a2 = tmp_path / "copy.result.h5"
    shutil.copy(out / "a.result.h5", a2)
    ens = tmp_path / "ens.h5"
    assert main(["ensemble", str(out / "a.result.h5"), str(a2), "--out", str(ens),
                 "--plots", str(tmp_path / "plots")]) == 0  # fmt: skip
    with h5py.File(ens, "r") as f, h5py.File(out / "a.result.h5", "r") as r:
        g = f["ensemble"]
        for grp, key in (("energy", "E_T_norm"), ("jamming", "sigma"), ("decay", "E_T_norm")):
            sd = g[grp][f"{key}_sd"][:]
            assert np.all(sd[np.isfinite(sd)] == 0.0), grp
            assert np.all(g[grp]["n"][:] == 2)
        t, e = g["energy"]["time"][:], g["energy"]["E_T_norm_mean"][:]
        assert np.allclose(e, np.interp(t, r["energy"]["time"][:], r["energy"]["E_T_norm"][:]))
        assert np.array_equal(g["distributions"]["P_vx_mean"][:], r["distributions"]["P_vx"][:])
        assert list(f.attrs["member_input_sha256"]) == [r.attrs["input_sha256"]] * 2
        member_exp = float(r["jamming"].attrs["exponent"])
        member_warned = [w for w in json.loads(r.attrs["warnings"]) if "late decay gamma" in w]
    capsys.readouterr()
    assert main(["report", str(ens), "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    assert {"sigma_exponent", "sigma_exponent_ci", "gamma", "gamma_ci", "n_members"} <= set(js)
    assert js["n_members"] == 2
    # the mean of identical curves is the member's curve: the same fit, to round-off
    assert js["sigma_exponent"] == pytest.approx(member_exp, rel=1e-9)
    # what the member's own gamma cannot support, the ensemble's cannot either (toy: short)
    ens_warned = [w for w in js["warnings"] if "ensemble late decay gamma" in w]
    assert bool(ens_warned) == bool(member_warned)
    assert len(list((tmp_path / "plots").glob("ensemble_*.png"))) == 6  # ENSEMBLE_PLOTS


def test_ensemble_of_a_campaign_is_the_mean_of_its_members(serial, tmp_path, capsys):
    _, out = serial
    ens = tmp_path / "ens.h5"
    assert main(["ensemble", "--campaign", str(out), "--out", str(ens)]) == 0
    with h5py.File(ens, "r") as f:
        g = f["ensemble"]["energy"]
        t, mean, sd = g["time"][:], g["E_T_norm_mean"][:], g["E_T_norm_sd"][:]
        assert list(f.attrs["member_labels"]) == ["a", "b_pngs"]
    curves = []
    for lab in ("a", "b_pngs"):
        with h5py.File(out / f"{lab}.result.h5", "r") as r:
            curves.append(np.interp(t, r["energy"]["time"][:], r["energy"]["E_T_norm"][:]))
    assert np.allclose(mean, (curves[0] + curves[1]) / 2)
    assert np.allclose(sd, np.abs(curves[0] - curves[1]) / np.sqrt(2))
    assert np.any(sd > 0)  # two different videos
    capsys.readouterr()
    assert main(["ensemble", "--campaign", str(out), "--out", str(ens)]) == 1
    assert "exists" in capsys.readouterr().err  # never replaced without --overwrite


def test_ensemble_refuses_or_flags_incompatible_settings(serial, inputs, tmp_path, capsys):
    _, out = serial
    cfg = tmp_path / "vf.toml"
    cfg.write_text('[jamming]\nvelocity_fraction = 0.4\nt_jam = "front"\n')
    other = tmp_path / "o"
    assert main(["batch", str(inputs / "a.cine"), "-c", str(cfg), "--px-per-cm", "12.5",
                 "--out", str(other), "--no-plots"]) == 0  # fmt: skip
    pair = [str(out / "b_pngs.result.h5"), str(other / "a.result.h5")]
    capsys.readouterr()
    assert main(["ensemble", *pair, "--out", str(tmp_path / "e.h5")]) == 1
    err = capsys.readouterr().err
    assert "jamming.velocity_fraction differs" in err and "--allow-mixed" in err
    assert "jamming.t_jam (t_jam's definition) differs (b_pngs=share, a=front)" in err
    assert not (tmp_path / "e.h5").exists()
    assert main(["ensemble", *pair, "--out", str(tmp_path / "e.h5"), "--allow-mixed"]) == 0
    with h5py.File(tmp_path / "e.h5", "r") as f:
        flags = json.loads(f["ensemble"].attrs["flags"])
    assert any("velocity_fraction" in x for x in flags) and any("t_jam" in x for x in flags)


def test_ensemble_plots_are_never_replaced_without_overwrite(serial, tmp_path, capsys):
    from granpiv.figures.campaign import ENSEMBLE_PLOTS

    _, out = serial
    ens, plots = tmp_path / "e.h5", tmp_path / "plots"
    plots.mkdir()
    (plots / "ensemble_sigma_tau.png").write_bytes(b"mine")
    members = [str(out / "a.result.h5"), str(out / "b_pngs.result.h5")]
    capsys.readouterr()
    # refused before any work: neither the ensemble file nor any plot is written
    assert main(["ensemble", *members, "--out", str(ens), "--plots", str(plots)]) == 1
    assert "ensemble_sigma_tau.png exist" in capsys.readouterr().err
    assert not ens.exists() and [p.name for p in plots.iterdir()] == ["ensemble_sigma_tau.png"]
    assert main(["ensemble", *members, "--out", str(ens)]) == 0
    assert main(["report", str(ens), "--plots", str(plots)]) == 1
    assert "--overwrite" in capsys.readouterr().err
    assert (plots / "ensemble_sigma_tau.png").read_bytes() == b"mine"
    assert main(["report", str(ens), "--plots", str(plots), "--overwrite"]) == 0
    assert sorted(p.name for p in plots.iterdir()) == sorted(f"{n}.png" for n in ENSEMBLE_PLOTS)
    assert (plots / "ensemble_sigma_tau.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["report", str(ens), "--plots", str(plots / "svg"), "--plot-format", "svg"]) == 0
    assert len(list((plots / "svg").glob("ensemble_*.svg"))) == len(ENSEMBLE_PLOTS)


CHROMIUM = Path("/usr/bin/chromium")


def test_index_page_in_a_headless_browser(serial, tmp_path):
    if not CHROMIUM.exists():
        pytest.skip("no /usr/bin/chromium (apt-get install chromium) for the browser test")
    _, out = serial
    page = out / "index.html"
    text = page.read_text()
    assert "http://" not in text and "https://" not in text  # self-contained
    assert "<link" not in text and "src=" not in text
    cmd = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu",
           "--disable-background-networking", "--disable-component-update", "--no-first-run",
           f"--user-data-dir={tmp_path / 'profile'}", "--dump-dom", page.as_uri()]  # fmt: skip
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
    except subprocess.TimeoutExpired:
        pytest.skip("chromium did not finish within 90 s on this machine")
    dom = res.stdout
    assert res.returncode == 0, res.stderr[-2000:]
    from html.parser import HTMLParser

    class Rows(HTMLParser):
        def __init__(self):
            super().__init__()
            self.rows, self.svgs, self.polylines, self.links = [], 0, 0, []

        def handle_starttag(self, tag, attrs):
            a = dict(attrs)
            if tag == "tr" and "data-label" in a:
                self.rows.append((a["data-label"], a.get("class")))
            self.svgs += tag == "svg"
            self.polylines += tag == "polyline"
            if tag == "a":
                self.links.append(a.get("href"))

    p = Rows()
    p.feed(dom)
    assert sorted(p.rows) == [("a", "ok"), ("b_pngs", "ok"), ("broken", "failed")]
    assert p.svgs == 2 and p.polylines == 2  # one E_T/E0 curve per analysed video
    assert "a.plots/energy_log.png" in p.links and "b_pngs.result.h5" in p.links
    assert "truncated" in dom  # the failure's error is on the page
    shot = tmp_path / "page.png"
    res = subprocess.run([*cmd[:-2], f"--screenshot={shot}", "--window-size=1400,600",
                          page.as_uri()], capture_output=True, timeout=90)  # fmt: skip
    assert res.returncode == 0 and shot.stat().st_size > 5000


def test_a_partial_of_the_same_key_is_resumed(inputs, tmp_path):
    from granpiv.campaign import jobs_from_paths
    from granpiv.io.provenance import input_sha256
    from granpiv.io.results import partial_path
    from granpiv.pipeline import analyze_video

    cfg = tmp_path / "small_blocks.toml"
    cfg.write_text("[pipeline]\nchunk_pairs = 8\n")
    args = ["batch", str(inputs / "a.cine"), "-c", str(cfg), "--px-per-cm", "12.5", "--no-plots"]
    assert main([*args, "--out", str(tmp_path / "ref")]) == 0
    job = jobs_from_paths([inputs / "a.cine"], config=str(cfg), px_per_cm=12.5)[0]
    out = tmp_path / "out"
    out.mkdir()
    sha = input_sha256(job.path)

    class Stop(Exception):
        pass

    def stop_after_two_blocks(done, total):
        if done >= 16:
            raise Stop

    with pytest.raises(Stop):  # an interrupted campaign task: 2 of 4 blocks stored
        analyze_video(job.path, out=out / "a.result.h5", config=job.config, px_per_cm=12.5,
                      config_text=job.config_text,
                      progress=stop_after_two_blocks, resume=True,
                      provenance={"input_sha256": sha, "campaign_key": job.key(sha)})  # fmt: skip
    with h5py.File(partial_path(out / "a.result.h5"), "r") as f:
        assert int(f.attrs["pairs_done"]) == 16
    assert main([*args, "--out", str(out)]) == 0
    assert _rows(out)["a"]["action"] == "resumed"
    assert_same_numbers(tmp_path / "ref" / "a.result.h5", out / "a.result.h5")
