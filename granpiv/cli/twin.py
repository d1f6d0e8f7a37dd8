"""``granpiv twin RESULT.h5 --out TWIN.h5``: the MD twin of an analysed experiment.

Also ``granpiv twin TWIN.h5`` (a twin file instead of a result): print its comparison again
and, with --plots, draw it, without re-running anything.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from granpiv.cli.options import config_option, overwrite_option


def _video_path(stored: str, result: Path, override: str | None) -> str:
    from granpiv.errors import InputError

    if override:
        return override
    p = Path(stored)
    for cand in (p, result.parent / p) if not p.is_absolute() else (p,):
        if cand.exists():
            return str(cand)
    raise InputError(
        f"the result's video {stored!r} is not found (relative to here or to {result.parent}); "
        "give it with --source"
    )


def load_twin_config(path) -> tuple[dict, str]:
    """A twin config: its ``[md]`` table (checked); analyze's sections are allowed and ignored
    (the result carries what analyze used)."""
    from granpiv.config import read_toml
    from granpiv.errors import ConfigError
    from granpiv.pipeline import SCHEMA, resolve_config_path

    if path is None:
        return {}, ""
    data, text = read_toml(resolve_config_path(path))
    for key in data:
        if key != "md" and key not in SCHEMA:
            raise ConfigError(f"unknown config section '{key}' (a twin reads [md])")
    md = data.get("md", {})
    if not isinstance(md, dict):
        raise ConfigError("config key 'md' must be a section [md]")
    return md, text


def format_comparison(data: dict, cmp: dict) -> str:
    tw = data["twin"]
    a = tw["attrs"]

    def f(v, fmt="{:.3f}"):
        return "n/a" if v is None or not v == v else fmt.format(v)

    lines = [
        f"twin                {data['n_particles']} disks, sigma = {a['sigma_cm']:.4f} cm, "
        f"c = {a['c_cm_per_s']:.4g} cm/s, model {a['model']}",
        f"start               t = {a['t_start']:+.4f} s from t0 (frame "
        f"{data['attrs'].get('frame', '?')}), velocities by {data['attrs'].get('velocities', '?')}",
        f"t_jam ({a.get('t_jam_definition', 'share')})".ljust(20)
        + f"experiment {f(cmp['t_jam_experiment'], '{:.4f}')} s, "
        f"twin {f(cmp['t_jam_twin'], '{:.4f}')} s "
        f"(twin's share/front: {f(a.get('t_jam_share'), '{:.4f}')}/"
        f"{f(a.get('t_jam_front'), '{:.4f}')} s)",
        f"E_T/E0 at t_jam     experiment {f(cmp['E_at_tjam_experiment'])}, "
        f"twin {f(cmp['E_at_tjam_twin'])}",
        f"E_T/E0 at the end   experiment {f(cmp['E_end_experiment'])}, "
        f"twin {f(cmp['E_end_twin'])} (t = {tw['time'][-1]:.3f} s)",
        f"|twin - experiment| E_T/E0 over 0 .. 2 t_jam: rms {f(cmp['rms_E'])}, "
        f"max {f(cmp['max_E'])}",
    ]
    notes = json.loads(a.get("notes", "[]"))
    lines += [f"note: {n}" for n in notes]
    return "\n".join(lines)


@click.command(name="twin")
@click.argument("result", type=click.Path(dir_okay=False))
@click.option("--out", "out", type=click.Path(dir_okay=False), default=None,
              help="Twin file (HDF5) [default: RESULT name + .twin.h5].")  # fmt: skip
@config_option(
    "TOML with an [md] table: A, beta, mu, clip_attractive, c_cm_per_s [default: the "
    "paper's 10, 1, 0.5, false, 3e5]."
)
@click.option("--frame", type=int, default=None,
              help="Frame of the measured start [default: the latest frame at least two "
              "frames before the result's t0].")  # fmt: skip
@click.option("--t-end", "t_end", type=float, default=None,
              help="End of the run, s from t0 [default: the video's last frame].")  # fmt: skip
@click.option("--velocities", type=click.Choice(["link", "piv"]), default="link",
              help="Particle velocities: linked detections of the pre-contact frames "
              "(default, more accurate) or the result's PIV field at each particle.")  # fmt: skip
@click.option("--radius-px", type=float, default=None,
              help="Disk radius, px [default: estimated from the frame].")  # fmt: skip
@click.option("--source", type=click.Path(), default=None,
              help="The video, when it is no longer where the result says.")  # fmt: skip
@click.option("--video", "video_out", type=click.Path(), default=None,
              help="Film the twin with the same camera (size, px/cm, fps): .cine, .h5 or a "
              "folder of PNGs, with VIDEO stem + .truth.h5 as its ground truth.")  # fmt: skip
@click.option("--realism", type=click.Choice(["ideal", "paper"]), default="paper",
              help="Rendering preset of --video.")  # fmt: skip
@click.option(
    "--plots",
    type=click.Path(file_okay=False),
    default=None,
    help="Write twin_comparison.png (E_T/E0, Sigma(tau), fronts) into this folder.",
)
@click.option("--threads", type=click.IntRange(min=1), default=None, help="MD threads.")
@overwrite_option("Replace existing output files.")
def command(result, out, config_path, frame, t_end, velocities, radius_px, source, video_out,
            realism, plots, threads, overwrite):  # fmt: skip
    """Simulate the experiment analysed in RESULT.h5 from its own measured start.

    Detects every particle in a pre-contact frame, takes their velocities, builds the MD state
    (sigma = the measured median radius, walls = the [roi] of the analysis or the image
    bounds) and runs the paper's contact model to the video's end.  TWIN.h5 holds the
    trajectory (cm, cm/s, rad/s) and /twin/time (s, same origin as the result's
    /energy/time: the experiment's t0), /twin/E_T_norm, /twin/E_R_norm (E0 = the twin's
    pre-contact E_T), /twin/jammed_share and t_jam by analyze's definitions.
    """
    from granpiv.errors import InputError
    from granpiv.io.safe import atomic_output, check_output
    from granpiv.synth import twin as T

    res_path = Path(result)
    if _report_existing_twin(res_path, plots, overwrite):
        return
    exp, info, piv = _read_result(res_path, frame, velocities)
    ref, k0, first = info["ref"], info["k0"], info["first"]
    if out is None:
        out = str(res_path.with_name(res_path.stem.removesuffix(".result") + ".twin.h5"))
    video = _video_path(info["video"], res_path, source)
    check_output(out, overwrite=overwrite, inputs=[result, video, config_path])
    truth_out = None
    if video_out is not None:
        vp = Path(video_out.rstrip("/"))
        truth_out = str(vp.parent / (vp.stem + ".truth.h5"))
        if Path(video_out).exists() and not overwrite:
            raise InputError(f"{video_out} exists (use --overwrite to replace it)")
        check_output(truth_out, overwrite=overwrite, inputs=[result, video, out])
    if plots:  # before the MD: the comparison plot is not replaced without --overwrite
        from granpiv.io.safe import check_folder_output

        check_folder_output(plots, names=["twin_comparison.png"], overwrite=overwrite,
                            inputs=[result, video])  # fmt: skip
    md_section, _ = load_twin_config(config_path)
    model, c = T.md_settings(md_section)
    if ref >= k0:
        raise InputError(f"--frame {ref} is not before the first contact (frame {k0})")
    if ref < first:
        raise InputError(f"--frame {ref} is before the analysed range (from frame {first})")
    m, cam = _measure(video, info, radius_px, velocities, piv)
    t_end_s = cam["t_last_video"] - exp["t0"] if t_end is None else float(t_end)
    setup = T.twin_setup(m, t0_s=exp["t0"], fps=cam["fps"], walls_px=cam["walls"], model=model,
                         c_cm_per_s=c)  # fmt: skip
    click.echo(
        f"{len(m)} disks in frame {ref} (t = {setup.t_start_s:+.4f} s from t0), sigma = "
        f"{setup.units.sigma_cm:.4f} cm; simulating to {t_end_s:.3f} s ...",
        err=True,
    )
    run = T.run_twin(setup, t_end_s=t_end_s, threads=threads)
    cfg = info["cfg"]
    jc = cfg["jamming"]
    jam = T.twin_jamming(run, x_contact_cm=info["x_contact"],
                         velocity_fraction=jc["velocity_fraction"],
                         jammed_fraction=jc["jammed_fraction"], grid_x_cm=info["gx"],
                         grid_y_cm=info["gy"], window_cm=cfg["piv"]["window"] / info["px_per_cm"],
                         definition=jc.get("t_jam", "share"),
                         radius_cm=setup.units.sigma_cm)  # fmt: skip
    attrs = {
        "command": " ".join(["granpiv", "twin", *sys.argv[2:]]),
        "result": str(result),
        "video": str(video),
        "frame": int(ref),
        "velocities": velocities,
        "t0": exp["t0"],
    }
    with atomic_output(out) as tmp:
        T.write_twin(tmp, run, jam, setup, m, experiment=exp, attrs=attrs)
    data = T.read_twin(out)
    click.echo(format_comparison(data, T.comparison(data)))
    click.echo(f"twin: {out} ({run.seconds:.1f} s of MD)")
    if video_out is not None:
        _film(run, setup, cam, video_out, truth_out, realism, overwrite, result)
    if plots:
        from granpiv.figures.twin import write_twin_plot

        click.echo(f"plot: {write_twin_plot(data, plots, overwrite=overwrite)}")


def is_twin(path) -> bool:
    """Is ``path`` a file written by ``granpiv twin``?"""
    import h5py

    from granpiv.synth import twin as T

    try:
        with h5py.File(path, "r") as f:
            return f.attrs.get("kind") == T.TWIN_KIND
    except OSError:
        return False


def report_twin(path, *, as_json: bool, plots, overwrite: bool, fmt: str = "png") -> None:
    """``granpiv report TWIN.h5 [--json] [--plots DIR]``: the twin against its experiment."""
    from granpiv.io.safe import check_folder_output
    from granpiv.synth import twin as T

    if plots:
        names = [f"twin_comparison.{fmt}"]
        check_folder_output(plots, names=names, overwrite=overwrite, inputs=[path])
    data = T.read_twin(path)
    cmp = T.comparison(data)
    if as_json:
        click.echo(json.dumps(cmp, indent=2, default=float))
    else:
        click.echo(format_comparison(data, cmp))
    if plots:
        from granpiv.figures.twin import write_twin_plot

        written = write_twin_plot(data, plots, fmt=fmt, overwrite=overwrite)
        if not as_json:
            click.echo(f"plot: {written}")


def _report_existing_twin(path: Path, plots, overwrite: bool) -> bool:
    """When ``path`` is a twin file: print its comparison (and draw it) and return True."""
    if not path.exists() or not is_twin(path):
        return False
    report_twin(path, as_json=False, plots=plots, overwrite=overwrite)
    return True


def _read_result(path: Path, frame, velocities) -> tuple[dict, dict, dict | None]:
    """(the experiment's curves, what the twin needs of the result, the PIV field of the
    start frame's pair when ``velocities`` is "piv")."""
    import numpy as np

    from granpiv.analysis.results import read_result
    from granpiv.errors import FormatError
    from granpiv.io.results import open_result, read_piv_pair

    with open_result(path) as f:
        r = read_result(f)
        if r.config is None:
            raise FormatError(f"{path}: the result does not record its effective settings "
                              "(written by an older granpiv): analyse the video again")  # fmt: skip
        jm, en = r.jamming, r.energy
        k0 = int(en.t0_frame)
        first = r.frames.first
        ref = k0 - 2 if frame is None else int(frame)
        info = {
            "video": str(r.run.input),
            "px_per_cm": float(r.px_per_cm),
            "cfg": r.config,
            "fps": r.frames.fps,
            "k0": k0,
            "first": first,
            "ref": ref,
            "x_contact": float(r.geometry.x_contact),
            "gx": r.piv.x,
            "gy": r.piv.y,
        }
        exp = {
            "time": en.time,
            "E_T_norm": en.E_T_norm,
            "jammed_share": jm.jammed_share,
            "front_left": jm.front_left,
            "front_right": jm.front_right,
            "t_jam": float(jm.t_jam),
            "t_jam_share": float(jm.t_jam_share),
            "t_jam_front": float("nan") if jm.t_jam_front is None else float(jm.t_jam_front),
            "t_jam_definition": str(jm.t_jam_definition),
            "t0": float(en.t0),
        }
        piv = None
        if velocities == "piv":
            i = int(np.clip(ref - first, 0, r.piv.n_pairs - 1))
            p = read_piv_pair(f, i)
            piv = {"x": info["gx"], "y": info["gy"], "u": p.u, "v": p.v}
    return exp, info, piv


def _measure(video, info, radius_px, velocities, piv):
    """The measured start (granpiv.synth.twin.measure_particles) and the camera's facts."""
    import numpy as np

    from granpiv.io import open_frames
    from granpiv.synth import twin as T

    cfg = info["cfg"]
    src = open_frames(video)
    try:
        fps = info["fps"]
        times = np.asarray(src.times, dtype=np.float64)
        if not fps > 0:
            fps = float(1.0 / np.median(np.diff(times)))
        mask = None
        if any(cfg.get("roi", {}).values()):
            from granpiv.image import roi_from_config, roi_mask

            roi = roi_from_config(cfg["roi"])
            mask = None if roi is None else roi_mask(roi, src.shape)
        m = T.measure_particles(src, info["ref"], px_per_cm=info["px_per_cm"],
                                last_frame=info["k0"] - 1, radius_px=radius_px,
                                velocities=velocities, piv=piv, mask=mask)  # fmt: skip
        cam = {
            "fps": fps,
            "walls": T.walls_from_roi(cfg.get("roi"), src.shape),
            "t_last_video": float(times[-1]),
            "shape": src.shape,
            "bit_depth": int(getattr(src, "bit_depth", 8) or 8),
        }
    finally:
        src.close()
    return m, cam


def _film(run, setup, cam, video_out, truth_out, realism, overwrite, result) -> None:
    """--video: the twin filmed with the experiment's camera (size, px/cm, fps)."""
    from granpiv.synth import Camera
    from granpiv.synth.video import make_video

    shape = cam["shape"]
    camera = Camera(px_per_cm=setup.px_per_cm, width=int(shape[1]), height=int(shape[0]),
                    fps=cam["fps"], bit_depth=max(8, min(cam["bit_depth"], 16)),
                    origin_px=(setup.walls_px[0], setup.walls_px[1]),
                    sigma_cm=setup.units.sigma_cm)  # fmt: skip
    extra = {"twin_of": str(result), "t0_twin": setup.t_start_s}
    vr = make_video(run.trajectory, camera, video_out, realism=realism, truth_path=truth_out,
                    units=setup.units, overwrite=overwrite, truth_attrs=extra)  # fmt: skip
    click.echo(f"video: {vr.path} ({vr.n_frames} frames), truth {truth_out}")
