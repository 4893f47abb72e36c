"""Ground-truth log of a SITL run: every state, control and load at the physics rate, streamed to disk.

Formats, chosen by the file's suffix (``mba sitl --log FILE``; ``mba fly`` writes ``truth.h5``):

- ``.h5`` (HDF5, read with :func:`read_truth` or any HDF5 tool: h5py, h5dump, HDFView): written as it goes.
  Rows are buffered ``chunk_rows`` at a time (:data:`CHUNK_ROWS` = 100: 1 s at 100 Hz) in fixed
  arrays, so the writer's memory does not grow with the length of the run; every full chunk is appended
  to chunked, resizable datasets and flushed. The file is in SWMR mode (single writer, multiple readers):
  it can be read while it is written (``h5py.File(path, "r", libver="latest", swmr=True)``, or
  :func:`read_truth`, which trims every row dataset to the rows all of them have), and after a kill -9
  of the SITL everything up to the last flushed chunk is there (at most ``chunk_rows`` rows are lost).
  Every row dataset has the shape below with K growing; the per-run arrays are datasets of their own,
  ``config_json`` is a file attribute and ``departure_json`` a one-element dataset (JSON ``null`` until a
  departure ends the run).
- ``.npz`` (``numpy.load``, as before): streamed the same way into ``FILE.partial.h5`` during the run,
  then converted one array at a time into the ``.npz`` (temporary file, then rename) when the run ends,
  and the partial file removed; a killed run leaves ``FILE.partial.h5``, readable as above.
- no file: :class:`TruthLog` keeps the rows in memory (:meth:`TruthLog.arrays`, for tests and tools).

Arrays (K samples, N aircraft, S lattice strips, W wing strips, SI units):

| key | shape | content |
| --- | --- | --- |
| ``t_s`` | (K,) | simulation time (s) |
| ``q`` | (K, 7 + 2(N-1)) | generalized coordinates (docs/conventions.md) |
| ``u`` | (K, 6 + 2(N-1)) | generalized speeds |
| ``udot`` | (K, 6 + 2(N-1)) | their time derivatives |
| ``euler_rad`` | (K, N, 3) | roll, pitch, yaw of every aircraft (3-2-1) |
| ``position_ned_m`` | (K, N, 3) | CG of every aircraft |
| ``airspeed_m_s`` | (K, N) | true airspeed at every CG |
| ``controls`` | (K, 5N) | actual actuator positions (rad; thrust N), order of ``control_names`` |
| ``commands`` | (K, 5N) | commands received for the step that follows |
| ``force_body_n``, ``torque_body_n_m`` | (K, N, 3) | total applied loads per aircraft (body axes) |
| ``joint_force_n``, ``joint_moment_n_m`` | (K, N, 3) | load from the parent on every aircraft at its joint (its axes) |
| ``strip_cl`` | (K, S) | section lift coefficient of every strip |
| ``strip_airspeed_m_s`` | (K, S) | local airspeed of every strip |
| ``wind_ned_m_s`` | (K, N, 3) | mean wind over every aircraft's panels |
| ``wing_cl_over_clmax`` | (K, W) | stall margin c_l / c_l,max of every wing strip, spanwise order (``wing_strips``) |
| ``max_cl_over_clmax`` | (K, N) | largest c_l / c_l,max over every aircraft's wing strips (its worst strip) |
| ``max_cl_over_clmax_strip`` | (K, N) | lattice strip index of that worst strip (int; -1: no wing strip) |
| ``strip_owner``, ``strip_is_wing`` | (S,) | aircraft index and wing flag of every strip |
| ``strip_cl_max`` | (S,) | c_l,max of every strip (``Lattice.strip_cl_max``, the value of the margins) |
| ``wing_strips`` | (W,) | lattice strip indices of the W wing strips, left tip -> right tip of the formation |
| ``wing_strip_owner``, ``wing_strip_eta`` | (W,) | their aircraft and station on their surface (``strip_eta``) |
| ``wing_strip_y_m`` | (W,) | spanwise coordinate of their mid points in the reference geometry (common frame y, m) |
| ``control_names`` | (5N,) | channel names |
| ``config_json`` | () | JSON: airframe name, config hash, seed, dt, scenario source and events |
| ``departure_json`` | () | JSON: null, or the departure that ended the run (``t_s``, ``reason``, ``joint``, ``text``; :mod:`sitl.executive.departure`) |

Stall margin (:mod:`sitl.models.stall`): c_l / c_l,max of the wing strips (surfaces named ``wing_*``) at every
sample, from ``strip_cl`` and ``strip_cl_max``; 1 = local stall, the paper's limit is 0.9.

Determinism: in lockstep the same seed, scenario and command sequence give a bit-identical file's arrays.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from autopilot.interface import frames as fr
from autopilot.interface.atomic import atomic_write
from sitl.models import multibody as mb
from sitl.models import stall

CHUNK_ROWS = 100
"""Rows per chunk of a streamed log: 1 s at 100 Hz (the most a kill -9 loses)."""
ROW_KEYS = ("t_s", "q", "u", "udot", "euler_rad", "position_ned_m", "airspeed_m_s", "controls", "commands",
            "force_body_n", "torque_body_n_m", "joint_force_n", "joint_moment_n_m", "strip_cl",
            "strip_airspeed_m_s", "wind_ned_m_s", "wing_cl_over_clmax", "max_cl_over_clmax",
            "max_cl_over_clmax_strip")
"""The arrays with one row per sample, in file order."""
_JSON_BYTES = 4096
"""Room of the departure record (fixed length: SWMR forbids new objects or resized strings)."""


class TruthLog:
    """Collects :class:`sitl.executive.simulator.StepTruth` records and writes them as documented above.

    ``path``: a ``.h5`` or ``.npz`` file to stream to (None: rows kept in memory); ``chunk_rows``: rows
    buffered between two writes. Call :meth:`close` (or :meth:`save` without a path) at the end."""

    def __init__(self, sim, path=None, chunk_rows: int = CHUNK_ROWS):
        self.sim = sim
        self.stall = stall.for_simulator(sim)
        self.departure: dict | None = None
        """:meth:`sitl.executive.departure.Departure.as_dict` when the run ended in a departure"""
        self.path = None if path is None else Path(path)
        self.rows: dict[str, list] = {k: [] for k in ROW_KEYS}
        self.chunk_rows = int(chunk_rows)
        self.rows_written = 0
        self._buffer: dict[str, np.ndarray] | None = None
        self._filled = 0
        self._h5 = None
        if self.path is not None:
            if self.path.suffix not in (".h5", ".hdf5", ".npz"):
                raise ValueError(f"{self.path}: a truth log is .h5 (streamed HDF5) or .npz")
            self._h5_path = self.path.with_name(self.path.name + ".partial.h5") if self.path.suffix == ".npz" \
                else self.path
            try:  # the file is made now, from the shapes of the first truth: a bad path fails before the run
                self._open(self._row(sim.truth, np.zeros(5 * sim.airframe.n)))
            except OSError as exc:
                raise OSError(f"{self.path}: cannot write the truth log: {exc}") from None

    # ------------------------------------------------------------------ rows
    def _row(self, truth, commands) -> dict:
        pos, C = mb.body_poses(self.sim.formation, truth.q)
        ratio = self.stall.ratio(truth.strip_cl)
        worst, where = self.stall.worst(ratio)
        return {"t_s": truth.t_s, "q": truth.q, "u": truth.u, "udot": truth.udot, "euler_rad": fr.euler_321(C),
                "position_ned_m": pos, "airspeed_m_s": truth.airspeed_m_s, "controls": truth.controls,
                "commands": np.asarray(commands, float), "force_body_n": truth.force_body_n,
                "torque_body_n_m": truth.torque_body_n_m, "joint_force_n": truth.joint_force_n,
                "joint_moment_n_m": truth.joint_moment_n_m, "strip_cl": truth.strip_cl,
                "strip_airspeed_m_s": truth.strip_airspeed_m_s, "wind_ned_m_s": truth.wind_ned_cg_m_s,
                "wing_cl_over_clmax": ratio, "max_cl_over_clmax": worst, "max_cl_over_clmax_strip": where}

    def record(self, truth, commands) -> None:
        row = self._row(truth, commands)
        if self.path is None:
            for k in ROW_KEYS:
                self.rows[k].append(row[k])
            return
        i = self._filled
        for k in ROW_KEYS:
            self._buffer[k][i] = row[k]
        self._filled += 1
        if self._filled == self.chunk_rows:
            self.flush()

    @property
    def samples(self) -> int:
        """Rows recorded so far (on disk and buffered)."""
        return self.rows_written + self._filled if self.path is not None else len(self.rows["t_s"])

    @property
    def buffered_bytes(self) -> int:
        """Bytes the writer holds for rows not yet on disk (streamed: the fixed chunk buffer)."""
        if self.path is None:
            return sum(np.asarray(v[0]).nbytes * len(v) for v in self.rows.values() if v)
        return 0 if self._buffer is None else sum(b.nbytes for b in self._buffer.values())

    # ------------------------------------------------------------------ the per-run arrays
    def static_arrays(self) -> dict:
        """The arrays that do not grow (strip tables, names, configuration)."""
        sim = self.sim
        lat = sim.lattice
        sm = self.stall
        out = {"strip_owner": lat.strip_owner.copy(), "strip_is_wing": sim._wing_strips.copy(),
               "strip_cl_max": np.asarray(lat.strip_cl_max, float).copy(), "wing_strips": sm.wing_strips.copy(),
               "wing_strip_owner": sm.owner.copy(), "wing_strip_eta": sm.eta.copy(), "wing_strip_y_m": sm.y_m.copy(),
               "control_names": np.array(sim.model.control_names)}
        sc = sim.scenario
        config = {"airframe": sim.airframe.name, "config_hash": sim.airframe.config_hash, "seed": sim.seed,
                  "dt_s": sim.dt_s, "scenario": None if sc is None else sc.source,
                  "events": [] if sc is None else [[e.t_s, e.type, {k: (list(v) if isinstance(v, tuple) else v)
                                                                  for k, v in e.params.items()}] for e in sc.events]}
        out["config_json"] = np.array(json.dumps(config))
        out["departure_json"] = np.array(json.dumps(self.departure))
        return out

    def arrays(self) -> dict:
        """Every array of the log, from memory (a log without a path)."""
        if self.path is not None:
            raise ValueError("a streamed log is read back with read_truth(path)")
        return {**{k: np.asarray(v) for k, v in self.rows.items()}, **self.static_arrays()}

    def save(self, path) -> Path:
        """Write an in-memory log as .npz atomically (temporary file in the same folder, then rename)."""
        path = Path(path)
        with atomic_write(path) as fh:
            np.savez(fh, **self.arrays())
        return path

    # ------------------------------------------------------------------ streaming
    def _open(self, row: dict) -> None:
        import h5py

        self._buffer = {k: np.empty((self.chunk_rows, *np.shape(row[k])), dtype=np.asarray(row[k]).dtype)
                        for k in ROW_KEYS}
        if self._h5_path.exists():
            self._h5_path.unlink()
        f = h5py.File(self._h5_path, "w", libver="latest")
        static = self.static_arrays()
        for k, b in self._buffer.items():
            f.create_dataset(k, shape=(0, *b.shape[1:]), maxshape=(None, *b.shape[1:]), dtype=b.dtype,
                             chunks=(self.chunk_rows, *b.shape[1:]))
        for k, v in static.items():
            if k in ("config_json", "departure_json"):
                continue
            f.create_dataset(k, data=v.astype("S") if v.dtype.kind == "U" else v)
        f.attrs["config_json"] = str(static["config_json"])
        f.attrs["format"] = "mba-truth-1"
        f.attrs["chunk_rows"] = self.chunk_rows
        f.create_dataset("departure_json", data=np.array([b"null"], dtype=f"S{_JSON_BYTES}"))
        f.swmr_mode = True
        self._h5 = f

    def flush(self) -> None:
        """Append the buffered rows to the file and flush it (readers see them, a kill keeps them)."""
        if self._h5 is None or self._filled == 0:
            return
        n, m = self.rows_written, self._filled
        for k in ROW_KEYS:
            ds, buf = self._h5[k], self._buffer[k]
            ds.resize(n + m, axis=0)
            if m == self.chunk_rows:  # a whole chunk, chunk-aligned: written as it is (10x faster than a slice)
                ds.id.write_direct_chunk((n,) + (0,) * (buf.ndim - 1), buf.tobytes())
            else:  # the last rows of a run
                ds[n:n + m] = buf[:m]
        self._h5.flush()
        self.rows_written += m
        self._filled = 0

    def close(self) -> Path | None:
        """Flush the last rows, write the departure record, close; a ``.npz`` path is converted (one array
        at a time) and its partial HDF5 file removed. Returns the log's path (None without one)."""
        if self.path is None:
            return None
        if self._h5 is None:
            return self.path
        self.flush()
        self._h5["departure_json"][0] = json.dumps(self.departure).encode()[:_JSON_BYTES]
        self._h5.flush()
        self._h5.close()
        self._h5 = None
        if self.path.suffix == ".npz":
            import h5py

            with h5py.File(self._h5_path, "r") as f, atomic_write(self.path) as fh:
                np.savez(fh, **{k: _LazyArray(f, k) for k in f.keys() if k != "departure_json"}, config_json=np.array(
                    f.attrs["config_json"]), departure_json=np.array(_text(f["departure_json"][0])))
            os.unlink(self._h5_path)
        return self.path


class _LazyArray:
    """One dataset of an open HDF5 file, read only when numpy asks (np.savez converts one key at a time)."""

    def __init__(self, f, key: str):
        self.f, self.key = f, key

    def __array__(self, dtype=None, copy=None):
        data = self.f[self.key][()]
        if data.dtype.kind == "S":
            data = data.astype(str)
        return data if dtype is None else data.astype(dtype)


def _text(raw) -> str:
    return raw.decode() if isinstance(raw, bytes) else str(raw)


def read_truth(path) -> dict:
    """Every array of a truth log (.h5, also while it is written or after a kill; or .npz) as numpy arrays,
    keyed as documented above (names as str, ``config_json`` and ``departure_json`` as 0-d str arrays)."""
    path = Path(path)
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    import h5py

    with h5py.File(path, "r", libver="latest", swmr=True) as f:
        rows = [k for k in ROW_KEYS if k in f]
        for k in rows:
            f[k].refresh()
        k_rows = min((f[k].shape[0] for k in rows), default=0)  # rows every dataset has (mid-run: flushed ones)
        out = {k: f[k][:k_rows] for k in rows}
        for k in f.keys():
            if k not in out:
                data = f[k][()]
                out[k] = np.array(_text(data[0]).rstrip("\0")) if k == "departure_json" else (
                    data.astype(str) if data.dtype.kind == "S" else data)
        out["config_json"] = np.array(_text(f.attrs["config_json"]))
    return out


def read_departure(path) -> dict | None:
    """The departure record of a truth log (None: the run did not depart, or a log of before the record)."""
    raw = read_truth(path).get("departure_json")
    return None if raw is None else json.loads(str(raw))
