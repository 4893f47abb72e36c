"""Controller files ``params/controllers/NAME.npz``: save atomically, load with airframe-hash check.

Content (all plain arrays, loadable without pickle):
    format        "mba-controller-1"
    A, B, C, D    the (normalised) law u_n = K e_n, continuous (dt = 0) or discrete (dt > 0)
    inputs, outputs, states   signal names (inputs e_<y>, outputs the control names)
    D_u, D_e      normalisation matrices: u = D_u u_n over the outputs, e_n = D_e^-1 e over the inputs
    dt            sample time (s), 0 for a continuous law
    summary       JSON text: the design record (weights, gamma, orders, margins, ...)
    config_hash   sha256 of the airframe the law was designed for (autopilot.interface.airframe.Airframe.config_hash)
    airframe      that airframe's name
"""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import control as ct

from autopilot.interface.atomic import atomic_write

FORMAT = "mba-controller-1"


class ControllerMismatch(ValueError):
    """The controller file was designed for another airframe (config hash differs)."""


class ControllerFileError(ValueError):
    """The controller file is missing, unreadable or malformed; the message names file and fault."""


def controllers_dir() -> Path:
    """``$MBA_PARAMS_DIR/controllers`` or the repository's ``params/controllers``."""
    params = os.environ.get("MBA_PARAMS_DIR")
    base = Path(params) if params else Path(__file__).resolve().parents[2] / "params"
    return base / "controllers"


@dataclass(frozen=True)
class ControllerFile:
    """A loaded controller: the law's matrices and signal names, normalisation, design summary and airframe.

    Plain arrays, so that the flight code loads a law without python-control (whose import, with
    scipy.signal and matplotlib behind it, costs an autopilot process about 2 s of start-up);
    :attr:`K` builds the named ``control.StateSpace`` for the design and analysis tools on first use."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt_s: float               # sample time (s), 0 for a continuous law
    inputs: tuple[str, ...]   # e_<y> names, the law's inputs
    outputs: tuple[str, ...]  # control names, the law's outputs
    states: tuple[str, ...]
    D_u: np.ndarray
    D_e: np.ndarray
    summary: dict[str, Any]
    config_hash: str
    airframe: str
    path: Path

    @property
    def nstates(self) -> int:
        """Order of the law."""
        return self.A.shape[0]

    @cached_property
    def K(self) -> ct.StateSpace:
        """The law as a named ``control.StateSpace`` (discrete with dt_s, or continuous if dt_s is 0)."""
        import control as ct

        return ct.ss(self.A, self.B, self.C, self.D, self.dt_s if self.dt_s > 0 else 0, inputs=list(self.inputs),
                     outputs=list(self.outputs), states=list(self.states), name=self.path.stem)


def save_controller(name: str, K: ct.StateSpace, D_u: np.ndarray, D_e: np.ndarray, summary: dict[str, Any],
                    config_hash: str, airframe: str, folder: str | os.PathLike[str] | None = None) -> Path:
    """Write ``folder/NAME.npz`` (default :func:`controllers_dir`) via a temporary file and os.replace."""
    D_u, D_e = np.asarray(D_u, float), np.asarray(D_e, float)
    if D_u.shape != (K.noutputs, K.noutputs) or D_e.shape != (K.ninputs, K.ninputs):
        raise ValueError(f"D_u must be {K.noutputs}x{K.noutputs} and D_e {K.ninputs}x{K.ninputs}, "
                         f"got {D_u.shape} and {D_e.shape}")
    folder = controllers_dir() if folder is None else Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.npz"
    dt = float(K.dt) if K.isdtime(strict=True) else 0.0
    content = dict(format=np.array(FORMAT), A=K.A, B=K.B, C=K.C, D=K.D,
                   inputs=np.array(K.input_labels, dtype=str), outputs=np.array(K.output_labels, dtype=str),
                   states=np.array(K.state_labels, dtype=str), D_u=D_u, D_e=D_e, dt=np.array(dt),
                   summary=np.array(json.dumps(summary, sort_keys=True, allow_nan=False)),
                   config_hash=np.array(config_hash), airframe=np.array(airframe))
    with atomic_write(path) as fh:  # a committed parameter file, readable like the rest of params/
        np.savez(fh, **content)
    return path


def load_controller(path: str | os.PathLike[str], expected_hash: str, expected_airframe: str | None = None
                    ) -> ControllerFile:
    """Load and check a controller file; refuse another airframe's (ControllerMismatch) or a malformed
    file (ControllerFileError naming the file and the fault)."""
    path = Path(path)

    def fault(msg: str) -> ControllerFileError:
        return ControllerFileError(f"{path}: {msg}")

    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:  # truncated, not a zip
        raise fault(f"cannot be read as a controller .npz ({exc})") from None
    required = ("format", "A", "B", "C", "D", "inputs", "outputs", "states", "D_u", "D_e", "dt", "summary",
                "config_hash", "airframe")
    missing = [k for k in required if k not in data]
    if missing:
        raise fault(f"missing entries {missing}")
    if str(data["format"]) != FORMAT:
        raise fault(f"format {str(data['format'])!r}, expected {FORMAT!r}")
    A, B, C, D = (np.asarray(data[k]) for k in "ABCD")
    n, m, p = A.shape[0] if A.ndim == 2 else -1, len(data["inputs"]), len(data["outputs"])
    expected = {"A": (n, n), "B": (n, m), "C": (p, n), "D": (p, m), "D_u": (p, p), "D_e": (m, m),
                "states": (n,)}
    for key, shape in expected.items():
        if data[key].shape != shape:
            raise fault(f"{key} has shape {data[key].shape}, expected {shape}")
    for key in ("A", "B", "C", "D", "D_u", "D_e"):
        if not np.issubdtype(data[key].dtype, np.floating) or not np.isfinite(data[key]).all():
            raise fault(f"{key} must be finite floats")
    dt = float(data["dt"])
    if not dt >= 0.0:
        raise fault(f"dt must be >= 0, got {dt}")
    try:
        summary = json.loads(str(data["summary"]))
    except json.JSONDecodeError as exc:
        raise fault(f"summary is not JSON ({exc})") from None
    got, airframe = str(data["config_hash"]), str(data["airframe"])
    if got != expected_hash:
        expected_name = "" if expected_airframe is None else f"{expected_airframe!r} "
        raise ControllerMismatch(f"{path}: expected a controller for airframe {expected_name}with config hash "
                                 f"{expected_hash}, got one designed for airframe {airframe!r} with config hash {got}")
    names = {k: tuple(str(s) for s in data[k]) for k in ("inputs", "outputs", "states")}
    return ControllerFile(A.astype(float), B.astype(float), C.astype(float), D.astype(float), dt,
                          names["inputs"], names["outputs"], names["states"], data["D_u"], data["D_e"], summary, got,
                          airframe, path)
