"""One campaign case: its folder, its flight on the full stack, its row of results.

A case folder ``DIR/cases/CASE_ID/`` holds ``case.json`` (the factors and the flight definition, enough to
fly it again: ``mba fly --case DIR/cases/CASE_ID``), ``scenario.toml`` (the template with the factors
applied), ``plant_airframe.toml`` when the plant is perturbed, and ``run/`` (the flight's run folder:
summary.json, logs; report and plots when the spec asks for them). :func:`run_case` is what a Dask
worker runs; it takes and returns plain data (picklable), and never raises for a flight that fails:
the failure is the row's ``error``.
"""

from __future__ import annotations

import json
import math
import shutil
import time
import traceback
from pathlib import Path

from autopilot.interface.atomic import atomic_write

from .spec import toml_dumps

DEPARTURE_BANK_DIFFERENCE_DEG = 90.0
"""A flight whose largest bank difference between any two aircraft exceeds this has departed (when the
SITL does not report a departure itself)."""


def write_case(case_dir: Path, airframe: str, case_id: str, factors: dict, flight: dict, settings: dict) -> None:
    """The case folder's definition files (atomic writes)."""
    case_dir.mkdir(parents=True, exist_ok=True)
    with atomic_write(case_dir / "scenario.toml", "w") as fh:
        fh.write(toml_dumps(flight["scenario"]))
    if flight.get("airframe_overrides"):
        with atomic_write(case_dir / "plant_airframe.toml", "w") as fh:
            fh.write(toml_dumps(perturbed_airframe_content(airframe, flight["airframe_overrides"])))
    with atomic_write(case_dir / "case.json", "w") as fh:
        json.dump({"case_id": case_id, "airframe": airframe, "factors": factors,
                   "flight": {k: v for k, v in flight.items() if k != "scenario"}, "settings": settings}, fh,
                  indent=1, default=str)


def perturbed_airframe_content(airframe: str, overrides: dict) -> dict:
    """The airframe's content with ``overrides`` {"SECTION.KEY": (mode, value)} applied ('scale' multiplies
    the nominal value, element-wise for lists), re-validated by the airframe loader."""
    from autopilot.interface.airframe import _content, load_airframe, with_overrides

    af = load_airframe(airframe)
    content = _content(af)
    plain = {}
    for dotted, (mode, v) in overrides.items():
        section, key = dotted.split(".", 1)
        if section not in content or key not in content[section]:
            raise ValueError(f"airframe.{dotted}: no such key in {airframe}")
        nominal = content[section][key]
        if mode == "scale":
            v = [x * v for x in nominal] if isinstance(nominal, list) else nominal * v
        plain[dotted] = v
    perturbed = with_overrides(af, plain)  # raises AirframeError with the reason if out of range
    return _content(perturbed)


def _truth_log(run_dir: Path) -> Path | None:
    for name in ("truth.h5", "truth.npz"):
        if (run_dir / name).is_file():
            return run_dir / name
    return None


def _last_line(path: Path) -> str:
    try:
        lines = [x for x in path.read_text().splitlines() if x.strip()]
    except OSError:
        return f"no {path.name}"
    return lines[-1].strip() if lines else f"{path.name} is empty"


def run_case(case_dir: str, airframe: str, case_id: str, factors: dict, flight: dict, settings: dict) -> dict:
    """Fly one case on the engine of ``settings["engine"]`` (default the full two-process lockstep stack;
    'inprocess': :mod:`sitl.jobs.inprocess`); returns its results row (plain data):
    ``case_id``, the factors, the kept metrics, ``departed``, ``passed``, per-criterion ``pass_<metric>``,
    ``error`` (None or the reason), ``wall_s`` and ``run_dir``."""
    from sitl.jobs import report as rep
    from sitl.jobs.fly import fly

    case_dir = Path(case_dir)
    t0 = time.monotonic()
    row = {"case_id": case_id, **factors, "run_dir": str(case_dir / "run"), "error": None}
    try:
        write_case(case_dir, airframe, case_id, factors, flight, settings)
        run_dir = case_dir / "run"
        if run_dir.exists():
            shutil.rmtree(run_dir)  # an interrupted attempt: fly it again from the start
        plant = case_dir / "plant_airframe.toml" if flight.get("airframe_overrides") else None
        s = fly(airframe, scenario=str(case_dir / "scenario.toml"), out=str(run_dir), seed=int(flight["seed"]),
                controller=flight.get("controller"), aero=flight.get("aero"), report=bool(settings.get("report")),
                plant_airframe=str(plant) if plant else None, engine=settings.get("engine", "processes"),
                log=lambda *_: None)
        m = s.get("metrics")
        log = _truth_log(run_dir)
        if m is None and log is not None:
            m = rep.metrics(log, case_dir / "scenario.toml", airframe)
        if m is None:
            raise RuntimeError(f"no truth log (SITL exit {s.get('sitl_exit')}: {_last_line(run_dir / 'sitl.log')})")
        if s.get("script_error") and not s.get("departed"):  # a departure ends the script early: a result (as mba fly)
            row["error"] = f"ground-station script: {s['script_error']}"
        keep = settings.get("metrics")
        for k, v in m.items():
            if (keep is None or k in keep) and isinstance(v, (int, float)) and not isinstance(v, bool):
                row[k] = float(v)
        bank = float(m.get("max_bank_difference_any_deg", math.nan))
        row["departed"] = bool(s.get("departed", bank > DEPARTURE_BANK_DIFFERENCE_DEG))
        row["departure_time_s"] = s.get("departure_time_s")
        row["sitl_exit"] = s.get("sitl_exit")
        if log is not None and not settings.get("keep_logs"):
            log.unlink()
    except Exception as exc:  # noqa: BLE001 - a case that cannot fly is a failed row, not a failed campaign
        row["error"] = f"{type(exc).__name__}: {exc}"
        (case_dir / "error.txt").write_text(traceback.format_exc())
    row["wall_s"] = time.monotonic() - t0
    return row
