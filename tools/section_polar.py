"""Section polar of an airfoil at one Reynolds number with NeuralFoil, written as the table the lattice reads.

    python tools/section_polar.py --airfoil params/airfoils/fx63137.dat --re 6.68e5 \
        --out params/polars/fx63137_re668k.csv

The committed tables in ``params/polars/`` were made by this command (the header of each names its
arguments). NeuralFoil (Sharpe & Hansman, physics-informed neural network trained on XFoil; package
``neuralfoil``, model ``xlarge``, free transition with n_crit 9) gives c_l, c_d and c_m about the quarter
chord at incompressible conditions; Mach 0.1 at 20 km is well inside that. The table runs over a uniform
angle-of-attack grid (deg) from ``--alpha-min`` to ``--alpha-max``; below the first row the model's
confidence falls (separated lower surface), so the lattice extrapolates linearly there
(:mod:`autopilot.interface.polar`).
"""

from __future__ import annotations

import argparse
from importlib import metadata
import os
import sys
import tempfile
from pathlib import Path

import numpy as np


def read_dat(path: Path) -> np.ndarray:
    """Selig-format coordinates (x/c, y/c), first line the name."""
    rows = []
    for line in path.read_text().splitlines()[1:]:
        parts = line.split()
        if len(parts) == 2:
            rows.append((float(parts[0]), float(parts[1])))
    return np.array(rows)


def compute(coords: np.ndarray, re: float, alpha_deg: np.ndarray, n_crit: float = 9.0) -> dict:
    import neuralfoil as nf

    r = nf.get_aero_from_coordinates(coordinates=coords, alpha=alpha_deg, Re=re, n_crit=n_crit,
                                     model_size="xlarge")
    return {k: np.asarray(r[k], float) for k in ("CL", "CD", "CM", "analysis_confidence")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--airfoil", type=Path, required=True, help="Selig .dat coordinate file")
    ap.add_argument("--re", type=float, required=True, help="chord Reynolds number")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--alpha-min", type=float, default=-8.0)
    ap.add_argument("--alpha-max", type=float, default=24.0)
    ap.add_argument("--step", type=float, default=0.5)
    ap.add_argument("--n-crit", type=float, default=9.0)
    a = ap.parse_args(argv)
    alpha = np.arange(a.alpha_min, a.alpha_max + 0.5 * a.step, a.step)
    coords = read_dat(a.airfoil)
    r = compute(coords, a.re, alpha, a.n_crit)
    name = a.airfoil.read_text().splitlines()[0].strip()
    cmd = (f"python tools/section_polar.py --airfoil {a.airfoil.as_posix()} --re {a.re:g} --out {a.out.as_posix()}"
           f" --alpha-min {a.alpha_min:g} --alpha-max {a.alpha_max:g} --step {a.step:g} --n-crit {a.n_crit:g}")
    lines = [f"# airfoil: {name}", f"# reynolds: {a.re:g}", f"# n_crit: {a.n_crit:g}",
             f"# source: NeuralFoil {metadata.version('neuralfoil')} (model xlarge)",
             f"# command: {cmd}", "alpha_deg,cl,cd,cm_c4,confidence"]
    for i in range(alpha.size):
        lines.append(f"{alpha[i]:.3f},{r['CL'][i]:.6f},{r['CD'][i]:.6f},{r['CM'][i]:.6f},"
                     f"{r['analysis_confidence'][i]:.3f}")
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=a.out.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as fp:
        fp.write("\n".join(lines) + "\n")
    os.replace(tmp, a.out)
    print(f"wrote {a.out} ({alpha.size} rows)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
