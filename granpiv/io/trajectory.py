"""MD trajectories in HDF5: snapshots streamed in, a complete file moved into place.

Layout (all in the engine's reduced units; every dataset has a ``units`` attribute)::

    /            attrs: kind = "granpiv.md.trajectory", granpiv_version, created, model (JSON),
                        box (JSON, "null" without walls), units (JSON: sigma_cm, c_cm_per_s),
                        seed, dt, config (TOML text), command
    /time        (T,)      sigma/c
    /positions   (T, N, 2) sigma
    /velocities  (T, N, 2) c
    /omega       (T, N)    c/sigma
    /E_T, /E_R   (T,)      m c^2
    /contacts    (T,)      pairs

Snapshots are chunked one per chunk and appended as they come
(:class:`TrajectoryWriter`, usable as ``simulate(..., on_snapshot=writer.append)``), so memory
stays O(N).  The file is written as ``<name>.partial`` and renamed when closed without error.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from pathlib import Path

import h5py

from granpiv._version import __version__
from granpiv.errors import FormatError, InputError, check_interrupted, deferred_interrupts
from granpiv.md import Box, ContactModel, Snapshot, Trajectory, Units

KIND = "granpiv.md.trajectory"
_UNITS = {
    "time": "sigma/c",
    "positions": "sigma",
    "velocities": "c",
    "omega": "c/sigma",
    "E_T": "m c^2",
    "E_R": "m c^2",
    "contacts": "pairs",
}


class TrajectoryWriter:
    """Stream snapshots of one run into an HDF5 file.

    Parameters
    ----------
    path : str or Path
        Final file name.  Refuses to overwrite an existing file unless ``overwrite``.
    n : int
        Number of disks.
    model : ContactModel
    box : Box or None
    dt : float
        The run's time step (σ/c).
    units : Units, optional
    seed : int, optional
        Seed of the initial condition, when it was random.
    config : str, optional
        TOML text of the config the run came from.
    command : str, optional
    """

    def __init__(self, path, n, *, model, box, dt, units=None, seed=None, config="",
                 command="", overwrite=False):  # fmt: skip
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise InputError(f"{self.path} exists; choose another --out or remove it")
        self._tmp = self.path.with_name(self.path.name + ".partial")
        self.n = int(n)
        self._count = 0
        self._f = h5py.File(self._tmp, "w")
        a = self._f.attrs
        a["kind"] = KIND
        a["granpiv_version"] = __version__
        a["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        a["model"] = json.dumps(model.to_dict())
        a["box"] = json.dumps(None if box is None else box.to_dict())
        a["units"] = json.dumps((units or Units()).to_dict())
        a["seed"] = -1 if seed is None else int(seed)
        a["dt"] = float(dt)
        a["config"] = config or ""
        a["command"] = command or ""
        opts = dict(compression="gzip", compression_opts=1, shuffle=True)
        f = self._f
        n = self.n
        self._d = {
            "time": f.create_dataset("time", (0,), "f8", maxshape=(None,), chunks=(1024,)),
            "positions": f.create_dataset("positions", (0, n, 2), "f8", maxshape=(None, n, 2),
                                          chunks=(1, n, 2), **opts),
            "velocities": f.create_dataset("velocities", (0, n, 2), "f8",
                                           maxshape=(None, n, 2), chunks=(1, n, 2), **opts),
            "omega": f.create_dataset("omega", (0, n), "f8", maxshape=(None, n), chunks=(1, n),
                                      **opts),
            "E_T": f.create_dataset("E_T", (0,), "f8", maxshape=(None,), chunks=(1024,)),
            "E_R": f.create_dataset("E_R", (0,), "f8", maxshape=(None,), chunks=(1024,)),
            "contacts": f.create_dataset("contacts", (0,), "i8", maxshape=(None,),
                                         chunks=(1024,)),
        }  # fmt: skip
        for name, ds in self._d.items():
            ds.attrs["units"] = _UNITS[name]

    def append(self, snap: Snapshot) -> None:
        """Add one snapshot (the ``on_snapshot`` callback of :func:`granpiv.md.simulate`)."""
        k = self._count
        values = {
            "time": snap.time,
            "positions": snap.positions,
            "velocities": snap.velocities,
            "omega": snap.omega,
            "E_T": snap.E_T,
            "E_R": snap.E_R,
            "contacts": snap.contacts,
        }
        with deferred_interrupts():  # Ctrl-C waits for the snapshot's writes
            for name, ds in self._d.items():
                ds.resize(k + 1, axis=0)
                ds[k] = values[name]
        self._count += 1

    def close(self, ok: bool = True) -> None:
        """Close; move the file into place when ``ok``, else delete the partial file."""
        if self._f is None:
            return
        self._f.close()
        self._f = None
        if ok:
            try:
                check_interrupted()  # a Ctrl-C that Python lost: nothing is published
            except KeyboardInterrupt:
                self._tmp.unlink(missing_ok=True)
                raise
            os.replace(self._tmp, self.path)
        else:
            self._tmp.unlink(missing_ok=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(ok=exc_type is None)


def save_trajectory(path, traj: Trajectory, *, units=None, seed=None, config="", command="",
                    overwrite=False) -> Path:  # fmt: skip
    """Write a whole :class:`~granpiv.md.Trajectory` (with kept snapshots) to ``path``."""
    if len(traj.positions) != len(traj.time):
        raise InputError("the trajectory has no kept snapshots (keep_snapshots=False)")
    n = traj.positions.shape[1]
    with TrajectoryWriter(path, n, model=traj.model, box=traj.box, dt=traj.dt, units=units,
                          seed=seed, config=config, command=command,
                          overwrite=overwrite) as w:  # fmt: skip
        for k in range(len(traj.time)):
            w.append(Snapshot(k, float(traj.time[k]), traj.positions[k], traj.velocities[k],
                              traj.omega[k], float(traj.E_T[k]), float(traj.E_R[k]),
                              int(traj.contacts[k])))  # fmt: skip
    return Path(path)


def load_trajectory(path) -> tuple[Trajectory, dict]:
    """Read a trajectory file; return ``(trajectory, meta)``.

    ``meta`` holds ``units`` (a :class:`~granpiv.md.Units`), ``seed`` (None when not random),
    ``granpiv_version``, ``created``, ``config`` and ``command``.
    """
    p = Path(path)
    try:
        f = h5py.File(p, "r")
    except FileNotFoundError:
        raise InputError(f"trajectory file not found: {p}") from None
    except OSError as exc:
        raise FormatError(f"{p}: not an HDF5 file ({exc})") from None
    with f:
        if f.attrs.get("kind") != KIND:
            raise FormatError(f"{p}: not a granpiv MD trajectory (kind={f.attrs.get('kind')!r})")
        try:
            model = ContactModel(**json.loads(f.attrs["model"]))
            box_d = json.loads(f.attrs["box"])
            box = None if box_d is None else Box(**{**box_d, "tilt": tuple(box_d["tilt"])})
            units = Units(**json.loads(f.attrs["units"]))
            arrays = {name: f[name][()] for name in _UNITS}
            seed = int(f.attrs["seed"])
            meta = {
                "units": units,
                "seed": None if seed < 0 else seed,
                "granpiv_version": str(f.attrs["granpiv_version"]),
                "created": str(f.attrs["created"]),
                "config": str(f.attrs["config"]),
                "command": str(f.attrs["command"]),
            }
            dt = float(f.attrs["dt"])
        except (KeyError, TypeError, ValueError) as exc:
            raise FormatError(f"{p}: damaged trajectory file ({exc})") from None
    traj = Trajectory(model=model, box=box, dt=dt, steps=int(round(arrays["time"][-1] / dt))
                      if len(arrays["time"]) else 0, **arrays)  # fmt: skip
    return traj, meta


__all__ = ["TrajectoryWriter", "load_trajectory", "save_trajectory"]
