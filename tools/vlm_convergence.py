"""Panel-convergence study and timing of the VLM (sitl/vlm.py) on the design-basis formation.

Builds N = 10 rigid aircraft of the design basis (/work/shared/design-basis.md Sects. 1-2) tip to tip with
the generic `LiftingSurface`/`Lattice` API, evaluates C_L, C_Di, C_Y, C_l, C_m, C_n at alpha = 5 deg,
beta = 2 deg for increasing panel counts, compares them with a much finer lattice and times one fast
evaluation at the default count.

    /tmp/venv/bin/python tools/vlm_convergence.py [--quick] [--tail-z Z]

Geometry per aircraft (its body axes, origin at its CG, m): rectangular wing 21.527 x 3.2245, CG at 20 %
chord in the wing plane, zero-lift angle -8 deg (normals tilted), flaps of 25 % chord on each half;
horizontal tail 10.4 m^2, span 6.5 m, vertical tail 4.2 m^2, height 2.3 m, both quarter chords 9.0 m
behind the wing quarter chord, elevator and rudder 25 % chord; the outer aircraft's wings rolled by the
2.5 deg dihedral, CGs placed so that neighbouring wing tips coincide. The tail height is not in the
paper: ``TAIL_Z`` (assumed 0, the tails' root in the wing plane; ``--tail-z`` to vary).

Spacing: wing halves uniform (their panels meet those of the neighbour at the joints), sine towards the
two formation tips; horizontal-tail halves cosine (clustered at the fin junction, where the tailplane acts
as the fin's end plate: with sine-to-tip spacing the fin side force converges very slowly); fin cosine.

Result (see the printed table): the default, wing 4x2 per half, tailplane 2x1 per half, fin 3x1
(23 panels per aircraft, 230 in all), is within 0.5 % of the 3440-panel lattice in C_L, C_Di, C_l and
C_m. C_Y and C_n (a small difference of fin and wing terms) scatter by +-3 % and +-15 % between
lattices, the finest included, because of the fin-tailplane junction and the tails' position in the
discrete wing wake.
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
from sitl import vlm  # noqa: E402

SPAN, CHORD = 21.527, 3.2245
CG_FRAC = 0.20
ALPHA0 = math.radians(-8.0)
HT_AREA, HT_SPAN, VT_AREA, VT_HEIGHT, TAIL_ARM = 10.4, 6.5, 4.2, 2.3, 9.0
CS_FRAC = 0.25
DIHEDRAL = math.radians(2.5)
TAIL_Z = 0.0
HT_SPACING = "cosine"


@dataclass(frozen=True)
class Counts:
    """Panels per aircraft: wing (per half; ``tip_span`` on the two half-wings at the formation tips,
    0: same as ``wing_span``), horizontal tail (per half), vertical tail."""

    wing_span: int = 4
    wing_chord: int = 2
    tip_span: int = 0
    ht_span: int = 2
    ht_chord: int = 1
    vt_span: int = 3
    vt_chord: int = 1

    @property
    def tip(self) -> int:
        return self.tip_span or self.wing_span

    def label(self) -> str:
        return (f"wing {self.wing_span}x{self.wing_chord}/half (tip {self.tip}), HT {self.ht_span}x{self.ht_chord}"
                f"/half, VT {self.vt_span}x{self.vt_chord}")


DEFAULT = Counts()


def formation(n: int = 10, counts: Counts = DEFAULT, tail_z: float = TAIL_Z, precompute: bool = True,
              cd0: float = 0.0, **lattice_kw):
    """Lattice of the design-basis formation; controls per aircraft k: 4k left flap, 4k+1 right flap,
    4k+2 elevator, 4k+3 rudder. Returns (lattice, reference dict)."""
    x_le = CG_FRAC * CHORD
    x_qc = x_le - 0.25 * CHORD
    c_ht = HT_AREA / HT_SPAN
    c_vt = VT_AREA / VT_HEIGHT
    x_ht = x_qc - TAIL_ARM + 0.25 * c_ht
    x_vt = x_qc - TAIL_ARM + 0.25 * c_vt
    half = 0.5 * SPAN
    rolls = np.zeros(n)
    if n >= 3:
        rolls[0], rolls[-1] = DIHEDRAL, -DIHEDRAL  # wing roll about body x, right tip down positive
    tips_r = np.array([[x_le, half * math.cos(r), half * math.sin(r)] for r in rolls])
    tips_l = np.array([[x_le, -half * math.cos(r), -half * math.sin(r)] for r in rolls])
    # CG offsets such that neighbouring wing tips (the joints) coincide, centred on the formation
    offsets = np.zeros((n, 3))
    for k in range(1, n):
        offsets[k] = offsets[k - 1] + tips_r[k - 1] - tips_l[k]
    offsets[:, 1] -= 0.5 * (offsets[0, 1] + offsets[-1, 1])
    surfaces = []
    for k in range(n):
        tip_r, tip_l = tips_r[k], tips_l[k]
        centre = np.array([x_le, 0.0, 0.0])
        for side, tip in ((0, tip_l), (1, tip_r)):
            outer = (k == 0 and side == 0) or (k == n - 1 and side == 1)
            surfaces.append((vlm.LiftingSurface(
                centre, tip, CHORD, CHORD, n_chord=counts.wing_chord,
                n_span=counts.tip if outer else counts.wing_span,
                spacing="sine_tip" if outer else "uniform", control_chord_fraction=CS_FRAC,
                control_channel=4 * k + side, zero_lift_angle=ALPHA0, cl_max=1.38,
                name=f"AC{k + 1} wing {'LR'[side]}"), k))
        for side, sgn in ((0, -1.0), (1, 1.0)):
            surfaces.append((vlm.LiftingSurface(
                (x_ht, 0.0, tail_z), (x_ht, sgn * 0.5 * HT_SPAN, tail_z), c_ht, c_ht,
                n_chord=counts.ht_chord, n_span=counts.ht_span, spacing=HT_SPACING, control_chord_fraction=CS_FRAC,
                control_channel=4 * k + 2, name=f"AC{k + 1} HT {'LR'[side]}"), k))
        surfaces.append((vlm.LiftingSurface(
            (x_vt, 0.0, tail_z), (x_vt, 0.0, tail_z - VT_HEIGHT), c_vt, c_vt, n_chord=counts.vt_chord,
            n_span=counts.vt_span, spacing="cosine", control_chord_fraction=CS_FRAC, control_channel=4 * k + 3,
            name=f"AC{k + 1} VT"), k))
    wing_area = SPAN * CHORD
    lat = vlm.Lattice(surfaces, offsets, s_ref=wing_area, cd0=cd0, precompute=precompute, **lattice_kw)
    ref = {"S": n * wing_area, "b": n * SPAN, "c": CHORD, "origin": np.zeros(3)}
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
    ap.add_argument("--quick", action="store_true", help=f"coarser fine reference ({QUICK_FINE.label()})")
    ap.add_argument("--tail-z", type=float, default=TAIL_Z, help="tail root height in body z, m (default %(default)s)")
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
    print(f"10-aircraft formation, alpha 5 deg, beta 2 deg, tails at z = {args.tail_z:g} m; stability axes for "
          f"C_L, C_Di; C_Y, C_l, C_m, C_n in body axes about the formation centre; S {ref['S']:.1f} m^2, "
          f"b {ref['b']:.2f} m, c {ref['c']:.4f} m. Deviations from the finest lattice (last row).")
    print(f"{'panels':>6} " + " ".join(f"{k:>9}" for k in keys) + "  " + " ".join(f"{'d' + k:>7}" for k in keys)
          + "  panels per aircraft")
    for c, n, co in rows:
        d = {k: (co[k] / ref_row[k] - 1.0) * 100 for k in keys}
        mark = "  <- default" if c == DEFAULT else ("  <- fine reference" if c == fine else "")
        print(f"{n:6d} " + " ".join(f"{co[k]:9.6f}" for k in keys) + "  "
              + " ".join(f"{d[k]:6.2f}%" for k in keys) + f"  {c.label()}{mark}")
    t0 = time.perf_counter()
    lat, ref = formation(counts=DEFAULT, tail_z=args.tail_z)
    t_build = time.perf_counter() - t0
    t = time_evaluation(lat)
    print(f"\ndefault lattice: {lat.n_panels} panels, {lat.n_strips} strips, {lat.n_controls} control channels; "
          f"build {t_build * 1e3:.0f} ms; one evaluation (all {lat.n_owners} aircraft, median of 2000): "
          f"{t * 1e6:.1f} us")


if __name__ == "__main__":
    main()
