"""Panel-convergence study and timing of the VLM (sitl/models/vlm.py) on the design-basis formation.

Builds N = 10 rigid aircraft of the design basis (/work/shared/design-basis.md Sects. 1-2) tip to tip with
the generic `LiftingSurface`/`Lattice` API, evaluates C_L, C_Di, C_Y, C_l, C_m, C_n at alpha = 5 deg,
beta = 2 deg for increasing panel counts, compares them with a much finer lattice and times one fast
evaluation at the default count.

    python tools/vlm_convergence.py [--quick] [--tail-z Z]

Geometry: the hale10 airframe built by the project's own geometry (sitl.models.aerodynamics), zero-lift drag
off; ``--tail-z`` overrides the (assumed) tail height.

Spacing: wing halves uniform (their panels meet those of the neighbour at the joints), sine towards the
two formation tips; horizontal-tail halves cosine (clustered at the fin junction, where the tailplane acts
as the fin's end plate: with sine-to-tip spacing the fin side force converges very slowly); fin cosine.

The study's findings: ``docs/vortex-lattice.md``, *Panel counts*.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from autopilot.interface.airframe import load_airframe, with_overrides  # noqa: E402
from sitl.jobs.bench import formation_variant  # noqa: E402
from sitl.models import vlm  # noqa: E402
from sitl.models.aerodynamics import FormationAero, PanelCounts  # noqa: E402
from sitl.plant import formation_from_airframe  # noqa: E402

Counts = PanelCounts
DEFAULT = PanelCounts()


def label(c: PanelCounts) -> str:
    tip = c.tip_span or c.wing_span_half
    return (f"wing {c.wing_span_half}x{c.wing_chord}/half (tip {tip}), HT {c.htail_span_half}x{c.htail_chord}"
            f"/half, VT {c.vtail_span}x{c.vtail_chord}")


def formation(n: int = 10, counts: PanelCounts = DEFAULT, tail_z: float | None = None, precompute: bool = True,
              cd0: float = 0.0):
    """Lattice of the hale10 formation with n aircraft, built by the project's geometry
    (:func:`sitl.models.aerodynamics.aircraft_surfaces`); ``tail_z`` (body z of the tail root, m) overrides the
    airframe's tail height. Returns (lattice, reference dict)."""
    over = {"wing.cd0": cd0} if tail_z is None else {"wing.cd0": cd0, "horizontal_tail.height_m": -tail_z}
    af = with_overrides(formation_variant(load_airframe("hale10"), n), over)
    aero = FormationAero(af, formation_from_airframe(af), counts, precompute=precompute)
    lat = aero.lattice
    ref = {"S": n * aero.s_wing_m2, "b": n * af.wing.span_m, "c": af.wing.chord_m,
           "origin": lat.offsets.mean(axis=0)}
    return lat, ref


def coefficients(lat, ref, alpha: float, beta: float, V: float = 33.15, rho: float = 0.08891,
                 delta=None, full: bool = False):
    """C_L, C_Di, C_Y, C_l, C_m, C_n of the whole formation (stability axes for lift and drag, body axes
    of the reference configuration for the rest, moments about ref['origin'])."""
    N = lat.n_owners
    v = V * np.array([math.cos(alpha) * math.cos(beta), math.sin(beta), math.sin(alpha) * math.cos(beta)])
    vb = np.repeat(v[None], N, axis=0)
    om = np.zeros((N, 3))
    r = (vlm.solve_full if full else vlm.evaluate)(lat, vb, om, None, delta, rho)
    F = r.force_body.sum(axis=0)
    M = (r.moment_body + np.cross(lat.offsets - ref["origin"], r.force_body)).sum(axis=0)
    qS = 0.5 * rho * V * V * ref["S"]
    D = -F @ (v / V)
    L = F[0] * math.sin(alpha) - F[2] * math.cos(alpha)
    return {"CL": L / qS, "CDi": D / qS, "CY": F[1] / qS, "Cl": M[0] / (qS * ref["b"]),
            "Cm": M[1] / (qS * ref["c"]), "Cn": M[2] / (qS * ref["b"])}


def time_evaluation(lat, repeats: int = 2000) -> float:
    """Median wall time of one :func:`vlm.evaluate` call (s), inputs as in a simulation step."""
    N = lat.n_owners
    rng = np.random.default_rng(0)
    vb = np.repeat(np.array([[33.0, 0.5, 2.0]]), N, axis=0)
    om = rng.normal(0, 0.01, (N, 3))
    wind = rng.normal(0, 0.1, (lat.n_panels, 3))
    delta = rng.normal(0, 0.01, lat.n_controls)
    vlm.evaluate(lat, vb, om, wind, delta, 0.08891)
    times = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        vlm.evaluate(lat, vb, om, wind, delta, 0.08891)
        times[i] = time.perf_counter() - t0
    return float(np.median(times))


LADDER = [Counts(2, 1, 0, 1, 1, 1, 1), Counts(3, 1, 0, 2, 1, 2, 1), Counts(4, 1, 0, 2, 1, 3, 1), DEFAULT,
          Counts(6, 2, 0, 3, 1, 4, 1), Counts(4, 2, 0, 2, 2, 3, 2), Counts(8, 2, 0, 4, 2, 4, 2),
          Counts(16, 2, 16, 8, 2, 6, 2), Counts(16, 4, 16, 8, 4, 6, 4)]
FINE = Counts(32, 4, 32, 8, 4, 6, 4)
QUICK_FINE = Counts(16, 2, 16, 4, 2, 4, 2)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help=f"coarser fine reference ({label(QUICK_FINE)})")
    ap.add_argument("--tail-z", type=float, default=None, help="tail root height in body z, m (default: the airframe's)")
    args = ap.parse_args(argv)
    vlm.warmup()
    alpha, beta = math.radians(5.0), math.radians(2.0)
    fine = QUICK_FINE if args.quick else FINE
    ladder = [c for c in LADDER if c != fine] + [fine]
    rows = []
    for c in ladder:
        lat, ref = formation(counts=c, precompute=False, tail_z=args.tail_z)
        rows.append((c, lat.n_panels, coefficients(lat, ref, alpha, beta)))
    ref_row = rows[-1][2]
    keys = ("CL", "CDi", "CY", "Cl", "Cm", "Cn")
    tails = "the airframe's tail height" if args.tail_z is None else f"tails at z = {args.tail_z:g} m"
    print(f"10-aircraft formation, alpha 5 deg, beta 2 deg, {tails}; stability axes for "
          f"C_L, C_Di; C_Y, C_l, C_m, C_n in body axes about the formation centre; S {ref['S']:.1f} m^2, "
          f"b {ref['b']:.2f} m, c {ref['c']:.4f} m. Deviations from the finest lattice (last row).")
    print(f"{'panels':>6} " + " ".join(f"{k:>9}" for k in keys) + "  " + " ".join(f"{'d' + k:>7}" for k in keys)
          + "  panels per aircraft")
    for c, n, co in rows:
        d = {k: (co[k] / ref_row[k] - 1.0) * 100 for k in keys}
        mark = "  <- default" if c == DEFAULT else ("  <- fine reference" if c == fine else "")
        print(f"{n:6d} " + " ".join(f"{co[k]:9.6f}" for k in keys) + "  "
              + " ".join(f"{d[k]:6.2f}%" for k in keys) + f"  {label(c)}{mark}")
    t0 = time.perf_counter()
    lat, ref = formation(counts=DEFAULT, tail_z=args.tail_z)
    t_build = time.perf_counter() - t0
    t = time_evaluation(lat)
    print(f"\ndefault lattice: {lat.n_panels} panels, {lat.n_strips} strips, {lat.n_controls} control channels; "
          f"build {t_build * 1e3:.0f} ms; one evaluation (all {lat.n_owners} aircraft, median of 2000): "
          f"{t * 1e6:.1f} us")


if __name__ == "__main__":
    main()
