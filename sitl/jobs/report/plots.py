"""Plots of a flight in the style of the paper's Figs. 7-9, written atomically as PNG files."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from autopilot.interface.atomic import atomic_write


from sitl.jobs.report.metrics import (AIRSPEED_DROP_LIMIT_M_S, CL_OVER_CLMAX_LIMIT, YAW_RATE_LIMIT_DEG_S, _channels,
                                     _Flight, _shape_differences, _worst_per_aircraft)


def _png(fig, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    with atomic_write(path) as fh:
        fh.write(buf.getvalue())


def _marks(ax, f: _Flight) -> None:
    for c in f.cmds:
        ax.axvline(c.t_s, color="0.4", ls="--", lw=0.8)
    for ev in f.events:
        ax.axvline(float(ev[0]), color="tab:red", ls=":", lw=0.8)


def _all_aircraft(ax, f: _Flight, t, y, ylabel, legend=False, skip=()):
    import matplotlib.pyplot as plt

    cmap = plt.get_cmap("tab10")
    for k in range(f.n):
        if k in skip:
            continue
        ax.plot(t, y[:, k], color=cmap(k % 10), lw=1.0, label=f"AC{k + 1}")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    _marks(ax, f)
    if legend:
        ax.legend(ncol=min(f.n, 5), fontsize=7, loc="best")


def plot_flight(f: _Flight, out_dir: Path) -> list[str]:
    """One PNG per topic, every aircraft in each (paper Figs. 7-9 style); returns the file names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = f.t
    d = np.degrees
    files = []

    def new(rows, title):
        fig, axes = plt.subplots(rows, 1, figsize=(8, 2.4 * rows + 0.6), sharex=True, squeeze=False)
        fig.suptitle(f"{f.af.name}: {title}", fontsize=10)
        return fig, axes[:, 0]

    def done(fig, axes, name):
        axes[-1].set_xlabel("time (s)")
        fig.tight_layout()
        _png(fig, out_dir / name)
        plt.close(fig)
        files.append(name)

    # pitch
    fig, ax = new(2, "pitch angles and pitch differences")
    _all_aircraft(ax[0], f, t, d(f.euler[..., 1]), "pitch Theta (deg)", legend=True)
    if any(c.type == "pitch_step" for c in f.cmds):
        ax[0].plot(t, d(f.euler[0, f.m, 1] + f.targets["pitch_left_rad"]), "k--", lw=1.2, label="cmd left")
        ax[0].plot(t, d(f.euler[0, f.r, 1] + f.targets["pitch_right_rad"]), "k:", lw=1.2, label="cmd right")
        ax[0].legend(ncol=6, fontsize=7)
    _all_aircraft(ax[1], f, t, d(_shape_differences(f, 1)), "dTheta_i (deg)", skip=(f.m, f.r))
    done(fig, ax, "pitch.png")
    # bank
    fig, ax = new(2, "bank angles and bank differences")
    _all_aircraft(ax[0], f, t, d(f.euler[..., 0]), "bank Phi (deg)", legend=True)
    _all_aircraft(ax[1], f, t, d(_shape_differences(f, 0)), "dPhi_i = Phi_main - Phi_i (deg)", skip=(f.m,))
    done(fig, ax, "bank.png")
    # airspeed
    fig, ax = new(2, "airspeed at the CGs and lowest local airspeed along the span")
    _all_aircraft(ax[0], f, t, f.airspeed, "V at CG (m/s)", legend=True)
    drop = f.wing_speed - f.wing_speed[0]
    low = np.stack([drop[:, f.wing_owner == k].min(axis=1) if np.any(f.wing_owner == k) else np.zeros(t.size)
                    for k in range(f.n)], axis=1)
    _all_aircraft(ax[1], f, t, low, "lowest local V - trim (m/s)")
    lim_line = ax[1].axhline(-AIRSPEED_DROP_LIMIT_M_S, color="k", ls="-.", lw=1, label="limit -1.198 m/s")
    ax[1].legend(handles=[lim_line], fontsize=7)
    done(fig, ax, "airspeed.png")
    # local airspeed along the span
    fig, axs = plt.subplots(1, 1, figsize=(8, 3.4))
    order = np.argsort(f.wing_span_m)
    ys = f.wing_span_m[order]
    axs.plot(ys, f.wing_speed[0, order], "k-", lw=1, label="trim (t = 0)")
    axs.plot(ys, f.wing_speed.min(axis=0)[order], "tab:blue", lw=1, label="lowest in the run")
    axs.plot(ys, f.wing_speed.max(axis=0)[order], "tab:orange", lw=1, label="highest in the run")
    axs.plot(ys, f.wing_speed[0, order] - AIRSPEED_DROP_LIMIT_M_S, "k-.", lw=0.8, label="trim - 1.198 m/s")
    axs.set_xlabel("spanwise station from the formation centre (m, at t = 0)")
    axs.set_ylabel("local airspeed (m/s)")
    axs.grid(True, alpha=0.3)
    axs.legend(fontsize=7)
    axs.set_title(f"{f.af.name}: local airspeed along the span (wing strips)", fontsize=10)
    fig.tight_layout()
    _png(fig, out_dir / "airspeed_span.png")
    plt.close(fig)
    files.append("airspeed_span.png")
    # stall margin along the span over time
    if np.isfinite(f.wing_margin).any():
        files.append(plot_stall_margin(f, out_dir))
    # surfaces
    fig, ax = new(4, "control surface deflections")
    for a, kind, label in zip(ax, ("elevator", "flap_left", "flap_right", "rudder"),
                              ("elevator eta (deg)", "left flap (deg)", "right flap (deg)", "rudder zeta (deg)")):
        idx = _channels(f, kind)
        _all_aircraft(a, f, t, d(f.controls[:, idx]), label, legend=(kind == "elevator"))
    done(fig, ax, "surfaces.png")
    # thrust
    fig, ax = new(2, "thrust and propulsive power")
    ti = _channels(f, "thrust")
    _all_aircraft(ax[0], f, t, f.controls[:, ti], "thrust F (N)", legend=True)
    ax[0].plot(t, f.commands[:, ti].max(axis=1), color="k", ls=":", lw=0.8, label="highest command")
    for lim in (f.af.engine.thrust_min_n, f.af.engine.thrust_max_n):
        ax[0].axhline(lim, color="k", ls="-.", lw=0.8)
    power = (f.controls[:, ti] * f.airspeed).sum(axis=1)
    ax[1].plot(t, power / 1e3, "k", lw=1)
    ax[1].set_ylabel("sum F_k V_k (kW)")
    ax[1].grid(True, alpha=0.3)
    _marks(ax[1], f)
    done(fig, ax, "thrust.png")
    # altitude
    fig, ax = new(2, "altitude")
    ax[0].plot(t, f.altitude_m, "k", lw=1.2, label=f"AC{f.m + 1}")
    ax[0].plot(t, f.targets["altitude_m"], "k--", lw=1, label="target")
    ax[0].set_ylabel("altitude H (m)")
    ax[0].legend(fontsize=7)
    ax[0].grid(True, alpha=0.3)
    _marks(ax[0], f)
    climb = np.gradient(f.altitude_m, t) if t.size > 1 else np.zeros(t.size)
    ax[1].plot(t, climb, "k", lw=1)
    ax[1].set_ylabel("climb rate (m/s)")
    ax[1].grid(True, alpha=0.3)
    _marks(ax[1], f)
    done(fig, ax, "altitude.png")
    # heading
    fig, ax = new(2, "heading (azimuth)")
    _all_aircraft(ax[0], f, t, d(f.euler[0, :, 2] + f.d_euler[..., 2]), "heading Psi (deg)", legend=True)
    ax[0].plot(t, d(f.targets["heading_rad"]), "k--", lw=1.2, label="target")
    ax[1].plot(t, d(f.targets["heading_rad"] - f.heading_rad), "k", lw=1)
    ax[1].set_ylabel("Psi_target - Psi_main (deg)")
    ax[1].grid(True, alpha=0.3)
    _marks(ax[1], f)
    done(fig, ax, "heading.png")
    # yaw rate
    fig, ax = new(1, "yaw rate")
    _all_aircraft(ax[0], f, t, d(f.rates_all[..., 2]), "yaw rate r (deg/s)", legend=False)
    ax[0].plot(t, d(f.yaw_rate), "k", lw=1.6, label=f"AC{f.m + 1} (formation)")
    for s in (-1, 1):
        ax[0].axhline(s * YAW_RATE_LIMIT_DEG_S, color="k", ls="-.", lw=0.8)
    ax[0].legend(fontsize=7)
    done(fig, ax, "yaw_rate.png")
    # joint loads
    jf, jm = f._log_joint
    if jf is not None:
        fig, ax = new(2, "joint loads (parent on child, child axes)")
        _all_aircraft(ax[0], f, t, np.linalg.norm(jf, axis=2), "|joint force| (N)", legend=True, skip=(f.m,))
        _all_aircraft(ax[1], f, t, jm[..., 2], "joint yaw moment (N m)", skip=(f.m,))
        done(fig, ax, "joint_loads.png")
    return files


STALL_PLOT_MAX_COLUMNS = 1500
"""Time columns of the span x time map of stall_margin.png (longer logs: the largest value of each block)."""


def plot_stall_margin(f: _Flight, out_dir: Path, name: str = "stall_margin.png") -> str:
    """``stall_margin.png``: c_l / c_l,max of the wing strips along the span over time (map), and the worst
    strip of every aircraft over time with the 0.9 (paper) and 1.0 (stall) lines; returns the file name."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = f.t
    order = np.argsort(f.wing_span_m, kind="stable")
    ys = f.wing_span_m[order]
    r = f.wing_margin[:, order]
    block = max(1, int(math.ceil(t.size / STALL_PLOT_MAX_COLUMNS)))
    if block > 1:  # keep the peaks: the largest value of each block of samples
        n_b = t.size // block
        tm = t[:n_b * block].reshape(n_b, block)[:, 0]
        rm = np.nanmax(r[:n_b * block].reshape(n_b, block, -1), axis=1)
    else:
        tm, rm = t, r
    worst = _worst_per_aircraft(f)
    top = max(1.0, float(np.nanmax(r)))
    fig, ax = plt.subplots(2, 1, figsize=(8, 7.0), sharex=True, gridspec_kw={"height_ratios": [3, 2]},
                           layout="constrained")
    fig.suptitle(f"{f.af.name}: local stall margin c_l / c_l,max of the wing strips "
                 f"(white: {CL_OVER_CLMAX_LIMIT:g} contour and joints)", fontsize=10)
    mesh = ax[0].pcolormesh(tm, ys, rm.T, shading="nearest", cmap="viridis", vmin=min(0.0, float(np.nanmin(r))),
                            vmax=top)
    cb = fig.colorbar(mesh, ax=ax[0], location="top", pad=0.02, fraction=0.06, aspect=40)
    cb.set_label("c_l / c_l,max", fontsize=8)
    if np.nanmax(r) > CL_OVER_CLMAX_LIMIT:
        ax[0].contour(tm, ys, rm.T, levels=[CL_OVER_CLMAX_LIMIT], colors="w", linewidths=0.8)
    for k in range(f.n):  # joints between the aircraft
        sel = f.wing_owner[order] == k
        if k and sel.any():
            ax[0].axhline(ys[sel][0] - 0.5 * (ys[sel][0] - ys[np.nonzero(sel)[0][0] - 1]), color="w", lw=0.4, alpha=0.6)
    ax[0].set_ylabel("spanwise station (m, t = 0)")
    _marks(ax[0], f)
    _all_aircraft(ax[1], f, t, worst, "worst strip c_l / c_l,max", legend=True)
    ax[1].axhline(CL_OVER_CLMAX_LIMIT, color="k", ls="-.", lw=0.8)
    ax[1].axhline(1.0, color="tab:red", ls="-", lw=0.8)
    ax[1].set_xlabel("time (s)")
    _png(fig, out_dir / name)
    plt.close(fig)
    return name
