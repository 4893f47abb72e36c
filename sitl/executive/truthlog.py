"""Ground-truth log of a SITL run: every state, control and load at the physics rate.

File format: one NumPy ``.npz`` (``numpy.load``), written to a temporary file and renamed when the run
ends, with these arrays (K samples, N aircraft, S lattice strips, W wing strips, SI units):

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
from pathlib import Path

import numpy as np

from autopilot.interface import frames as fr

from autopilot.interface.atomic import atomic_write
from sitl.models import multibody as mb
from sitl.models import stall


class TruthLog:
    """Collects :class:`sitl.executive.simulator.StepTruth` records and writes them as documented above."""

    def __init__(self, sim):
        self.sim = sim
        self.rows: dict[str, list] = {k: [] for k in (
            "t_s", "q", "u", "udot", "euler_rad", "position_ned_m", "airspeed_m_s", "controls", "commands",
            "force_body_n", "torque_body_n_m", "joint_force_n", "joint_moment_n_m", "strip_cl",
            "strip_airspeed_m_s", "wind_ned_m_s", "wing_cl_over_clmax", "max_cl_over_clmax",
            "max_cl_over_clmax_strip")}
        self.stall = stall.for_simulator(sim)
        self.departure: dict | None = None
        """:meth:`sitl.executive.departure.Departure.as_dict` when the run ended in a departure"""

    def record(self, truth, commands) -> None:
        f = self.sim.formation
        pos, C = mb.body_poses(f, truth.q)
        r = self.rows
        r["t_s"].append(truth.t_s)
        r["q"].append(truth.q)
        r["u"].append(truth.u)
        r["udot"].append(truth.udot)
        r["euler_rad"].append(fr.euler_321(C))
        r["position_ned_m"].append(pos)
        r["airspeed_m_s"].append(truth.airspeed_m_s)
        r["controls"].append(truth.controls)
        r["commands"].append(np.asarray(commands, float))
        r["force_body_n"].append(truth.force_body_n)
        r["torque_body_n_m"].append(truth.torque_body_n_m)
        r["joint_force_n"].append(truth.joint_force_n)
        r["joint_moment_n_m"].append(truth.joint_moment_n_m)
        r["strip_cl"].append(truth.strip_cl)
        r["strip_airspeed_m_s"].append(truth.strip_airspeed_m_s)
        r["wind_ned_m_s"].append(truth.wind_ned_cg_m_s)
        ratio = self.stall.ratio(truth.strip_cl)
        worst, where = self.stall.worst(ratio)
        r["wing_cl_over_clmax"].append(ratio)
        r["max_cl_over_clmax"].append(worst)
        r["max_cl_over_clmax_strip"].append(where)

    def arrays(self) -> dict:
        out = {k: np.asarray(v) for k, v in self.rows.items()}
        sim = self.sim
        lat = sim.lattice
        out["strip_owner"] = lat.strip_owner.copy()
        out["strip_is_wing"] = sim._wing_strips.copy()
        out["strip_cl_max"] = np.asarray(lat.strip_cl_max, float).copy()
        sm = self.stall
        out["wing_strips"] = sm.wing_strips.copy()
        out["wing_strip_owner"] = sm.owner.copy()
        out["wing_strip_eta"] = sm.eta.copy()
        out["wing_strip_y_m"] = sm.y_m.copy()
        out["control_names"] = np.array(sim.model.control_names)
        sc = sim.scenario
        config = {"airframe": sim.airframe.name, "config_hash": sim.airframe.config_hash, "seed": sim.seed,
                  "dt_s": sim.dt_s, "scenario": None if sc is None else sc.source,
                  "events": [] if sc is None else [[e.t_s, e.type, {k: (list(v) if isinstance(v, tuple) else v)
                                                                  for k, v in e.params.items()}] for e in sc.events]}
        out["config_json"] = np.array(json.dumps(config))
        out["departure_json"] = np.array(json.dumps(self.departure))
        return out

    def save(self, path) -> Path:
        """Write the log atomically (temporary file in the same folder, then rename)."""
        path = Path(path)
        with atomic_write(path) as fh:
            np.savez(fh, **self.arrays())
        return path


def read_departure(path) -> dict | None:
    """The departure record of a truth log (None: the run did not depart, or a log of before the record)."""
    with np.load(path, allow_pickle=False) as z:
        if "departure_json" not in z.files:
            return None
        return json.loads(str(z["departure_json"]))
