"""Campaign specification: a scenario template, factors, metrics and pass criteria, read from TOML.

A spec (every key is checked; an error names the file, the line and the reason)::

    name = "demo3 gust sweep"
    airframe = "demo3"
    template = "S2"                 # scenario: a name of params/scenarios[/AIRFRAME] or a TOML path
    duration_s = 40.0               # optional: overrides the template's duration
    report = false                  # optional: each flight's plots and report.md (slow); metrics always
    metrics = ["max_bank_difference_any_deg"]   # optional: metrics kept (default: every number)

    [engine]                        # optional
    kind = "processes"              # the two-process lockstep stack (default), or "inprocess": the same
                                    # flight code in one process over the same wire (faster; no
                                    # ground-station commands in the template); mba campaign --engine overrides

    [sampling]                      # optional
    draws = 4                       # random draws of the random factors per grid point (default 1)
    seed = 1                        # seed of the draws (default 0)

    [[factor]]
    name = "amplitude_m_s"          # its column in results.parquet
    set = "event.1.amplitude_m_s"   # what it sets (below)
    values = [2.0, 4.0, 6.36]       # a grid, or one random draw per case:
                                    # uniform = [lo, hi], uniform_int = [lo, hi] (inclusive),
                                    # normal = [mean, sigma], choice = [a, b, ...]
    mode = "value"                  # or "scale": the value multiplies the template's (airframe keys)

    [[criterion]]
    metric = "max_bank_difference_any_deg"
    le = 6.0                        # one of le, ge, lt, gt, eq

What a factor sets (``set``): ``event.N.KEY`` (the N-th ``[[event]]`` of the template, 1-based),
``wind.north_m_s`` (or east, down), ``seed`` (the flight's sensor and turbulence seed),
``duration_s``, ``controller`` (a controller file path), ``aero`` ('linear' | 'polar') and
``airframe.SECTION.KEY`` (a perturbed airframe for the plant only: mass, CG, inertia, surface
effectiveness; the autopilot keeps the nominal airframe, as a real vehicle's flight code would).

Every case is keyed by a hash of everything that defines its flight (the resolved scenario, the plant's
airframe, seed, controller and aerodynamics), so a re-run reproduces it and ``--resume`` skips it.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sitl.jobs.fly import ENGINES

_TOP = {"name", "airframe", "template", "duration_s", "engine", "report", "metrics", "sampling", "factor",
        "criterion", "description"}
_FACTOR = {"name", "set", "values", "uniform", "uniform_int", "normal", "choice", "mode"}
_DRAWS = ("uniform", "uniform_int", "normal", "choice")
_OPS = {"le": lambda v, x: v <= x, "ge": lambda v, x: v >= x, "lt": lambda v, x: v < x,
        "gt": lambda v, x: v > x, "eq": lambda v, x: v == x}
_SET = re.compile(r"^(event\.\d+\.[a-z_]+|wind\.(north|east|down)_m_s|seed|duration_s|controller|aero|"
                  r"airframe\.[a-z_]+\.[a-z_0-9]+)$")


class SpecError(ValueError):
    """A campaign spec that cannot be flown; the message names the file, line and reason."""


@dataclass(frozen=True)
class Factor:
    """One factor: the column ``name``, what it ``sets``, and a grid (``values``) or a random ``draw``."""

    name: str
    sets: str
    values: tuple | None = None
    draw: tuple[str, tuple] | None = None
    mode: str = "value"


@dataclass(frozen=True)
class Criterion:
    """Pass if ``metric op limit`` (a missing or non-finite metric fails)."""

    metric: str
    op: str
    limit: Any

    def passes(self, value) -> bool:
        if value is None or (isinstance(value, float) and not math.isfinite(value)):
            return False
        return bool(_OPS[self.op](value, self.limit))

    @property
    def label(self) -> str:
        return f"{self.metric} {self.op} {self.limit}"


@dataclass
class CampaignSpec:
    """A parsed spec (see the module docstring); ``template``: the scenario file's TOML as a dict."""

    source: str
    name: str
    airframe: str
    template_path: Path
    template: dict
    factors: list[Factor]
    criteria: list[Criterion]
    metrics: list[str] | None = None
    duration_s: float | None = None
    engine: str = "processes"
    report: bool = False
    draws: int = 1
    sampling_seed: int = 0
    extra: dict = field(default_factory=dict)


def _line_of(text: str, pattern: str, start: int = 0) -> int:
    """1-based line of the first match of ``pattern`` at or after character ``start`` (0 if none)."""
    m = re.compile(pattern, re.M).search(text, start)
    if not m:
        return 0
    at = m.start() + len(m.group(0)) - len(m.group(0).lstrip())  # a leading ``^\s*`` may span blank lines
    return text.count("\n", 0, at) + 1


def _nth_table_line(text: str, table: str, k: int) -> int:
    """Line of the k-th (0-based) ``[[table]]`` header."""
    pos = 0
    for _ in range(k + 1):
        m = re.compile(rf"^\s*\[\[\s*{table}\s*\]\]", re.M).search(text, pos)
        if not m:
            return 0
        pos = m.end()
    return text.count("\n", 0, pos) + 1


def _resolve_template(template: str, airframe: str, base: Path) -> Path:
    from sitl.jobs.fly import scenarios_dir

    p = Path(template)
    for cand in ((base / p) if not p.is_absolute() else p, p,
                 scenarios_dir() / airframe / f"{template}.toml", scenarios_dir() / f"{template}.toml"):
        if cand.suffix == ".toml" and cand.is_file():
            return cand.resolve()
    raise FileNotFoundError(template)


def load_spec(path) -> CampaignSpec:
    """Parse and check a campaign spec file (:class:`SpecError` naming file and line on any mistake)."""
    from autopilot.interface.airframe import airframes_dir

    path = Path(path)
    src = str(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SpecError(f"{src}: cannot read: {exc.strerror or exc}") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{src}: TOML syntax error: {exc}") from exc

    def err(line: int, msg: str) -> SpecError:
        return SpecError(f"{src}:{line}: {msg}" if line else f"{src}: {msg}")

    for k in data:
        if k not in _TOP:
            raise err(_line_of(text, rf"^\s*{re.escape(k)}\s*="), f"unknown key {k!r} (known: {', '.join(sorted(_TOP))})")
    for k in ("airframe", "template"):
        if not isinstance(data.get(k), str) or not data[k]:
            raise err(_line_of(text, rf"^\s*{k}\s*="), f"'{k}' (a name) is required")
    af = data["airframe"]
    if not (airframes_dir() / f"{af}.toml").is_file():
        have = ", ".join(sorted(p.stem for p in airframes_dir().glob("*.toml")))
        raise err(_line_of(text, r"^\s*airframe\s*="), f"airframe {af!r}: not in params/airframes (have: {have})")
    try:
        tpath = _resolve_template(data["template"], af, path.parent)
    except FileNotFoundError:
        raise err(_line_of(text, r"^\s*template\s*="), f"template scenario {data['template']!r} not found "
                  "(a name of params/scenarios or a .toml path)") from None
    template = tomllib.loads(tpath.read_text())
    table = data.get("engine", {})
    if not isinstance(table, dict) or set(table) - {"kind"}:
        raise err(_line_of(text, r"^\s*(\[\s*engine\s*\]|engine\s*=)"), "[engine] takes kind "
                  f"(one of {', '.join(ENGINES)})")
    engine = table.get("kind", "processes")
    header = re.compile(r"^\s*\[\s*engine\s*\]", re.M).search(text)
    engine_line = _line_of(text, r"^\s*kind\s*=", header.end()) if header else 0
    if engine not in ENGINES:
        raise err(engine_line, f"engine kind {engine!r}: one of {', '.join(ENGINES)}")
    dur = data.get("duration_s")
    if dur is not None and (not isinstance(dur, (int, float)) or not math.isfinite(dur) or dur <= 0):
        raise err(_line_of(text, r"^\s*duration_s\s*="), f"duration_s must be a finite number > 0, got {dur!r}")
    metrics = data.get("metrics")
    if metrics is not None and (not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics)):
        raise err(_line_of(text, r"^\s*metrics\s*="), "metrics must be a list of metric names")
    sampling = data.get("sampling", {})
    if not isinstance(sampling, dict) or set(sampling) - {"draws", "seed"}:
        raise err(_line_of(text, r"^\s*\[\s*sampling\s*\]"), "[sampling] takes draws and seed")
    draws = sampling.get("draws", 1)
    if not isinstance(draws, int) or draws < 1:
        raise err(_line_of(text, r"^\s*draws\s*="), f"draws must be an integer >= 1, got {draws!r}")

    factors = []
    names = set()
    for i, f in enumerate(data.get("factor", [])):
        line = _nth_table_line(text, "factor", i)
        unknown = set(f) - _FACTOR
        if unknown:
            raise err(line, f"factor: unknown key(s) {sorted(unknown)} (known: {', '.join(sorted(_FACTOR))})")
        name, sets = f.get("name"), f.get("set")
        if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name or ""):
            raise err(line, f"factor: 'name' must be an identifier, got {name!r}")
        if name in names:
            raise err(line, f"factor {name!r}: defined twice")
        names.add(name)
        if not isinstance(sets, str) or not _SET.match(sets):
            raise err(line, f"factor {name!r}: 'set' = {sets!r} is not event.N.KEY, wind.north_m_s|east_m_s|down_m_s, "
                      "seed, duration_s, controller, aero or airframe.SECTION.KEY")
        m = re.match(r"event\.(\d+)\.", sets)
        if m and not 1 <= int(m.group(1)) <= len(template.get("event", [])):
            raise err(line, f"factor {name!r}: the template {tpath.name} has {len(template.get('event', []))} "
                      f"event(s), no event {m.group(1)}")
        kinds = [k for k in ("values",) + _DRAWS if k in f]
        if len(kinds) != 1:
            raise err(line, f"factor {name!r}: give exactly one of values, {', '.join(_DRAWS)}")
        kind = kinds[0]
        arg = f[kind]
        if not isinstance(arg, list) or not arg:
            raise err(line, f"factor {name!r}: {kind} must be a non-empty list")
        if kind in ("uniform", "uniform_int", "normal") and (len(arg) != 2 or not all(isinstance(a, (int, float)) for a in arg)):
            raise err(line, f"factor {name!r}: {kind} takes two numbers, got {arg!r}")
        if kind in ("uniform", "uniform_int") and arg[0] > arg[1]:
            raise err(line, f"factor {name!r}: {kind} lower bound {arg[0]} above upper {arg[1]}")
        mode = f.get("mode", "value")
        if mode not in ("value", "scale"):
            raise err(line, f"factor {name!r}: mode must be 'value' or 'scale', got {mode!r}")
        factors.append(Factor(name, sets, tuple(arg) if kind == "values" else None,
                              None if kind == "values" else (kind, tuple(arg)), mode))

    criteria = []
    for i, c in enumerate(data.get("criterion", [])):
        line = _nth_table_line(text, "criterion", i)
        ops = [k for k in c if k in _OPS]
        if not isinstance(c.get("metric"), str) or len(ops) != 1 or set(c) - set(_OPS) - {"metric"}:
            raise err(line, f"criterion: needs 'metric' and exactly one of {', '.join(_OPS)}, got {sorted(c)}")
        criteria.append(Criterion(c["metric"], ops[0], c[ops[0]]))

    spec = CampaignSpec(src, str(data.get("name", path.stem)), af, tpath, template, factors, criteria, metrics,
                        None if dur is None else float(dur), engine, bool(data.get("report", False)), draws,
                        int(sampling.get("seed", 0)))
    try:
        check_engine(spec, engine)
    except SpecError as exc:
        raise err(engine_line, str(exc)) from None
    try:
        for case in expand_cases(spec)[:1]:
            materialise(spec, case["factors"])
    except (KeyError, TypeError, ValueError) as exc:
        raise err(0, f"a case cannot be built from the template {tpath.name}: {exc}") from exc
    return spec


def check_engine(spec: CampaignSpec, engine: str) -> None:
    """Refuse (SpecError) an engine that cannot fly the spec's cases: the in-process engine has no ground
    station, so no ``[[command]]`` in the template."""
    if engine not in ENGINES:
        raise SpecError(f"engine {engine!r}: one of {', '.join(ENGINES)}")
    n = len(spec.template.get("command", []))
    if engine == "inprocess" and n:
        raise SpecError(f"the in-process engine flies no ground-station script, and the template "
                        f"{spec.template_path.name} has {n} [[command]] table(s): use the processes engine")


def _draw(rng: np.random.Generator, draw: tuple[str, tuple]):
    kind, a = draw
    if kind == "uniform":
        return float(rng.uniform(a[0], a[1]))
    if kind == "uniform_int":
        return int(rng.integers(int(a[0]), int(a[1]) + 1))
    if kind == "normal":
        return float(rng.normal(a[0], a[1]))
    return a[int(rng.integers(len(a)))]


def expand_cases(spec: CampaignSpec) -> list[dict]:
    """Every case: the grid's cross product, times ``draws`` draws of the random factors (reproducible:
    the draws come from ``sampling.seed``); each ``{"factors": {name: value}, "index": i}``."""
    grid = [f for f in spec.factors if f.values is not None]
    rand = [f for f in spec.factors if f.draw is not None]
    rng = np.random.default_rng(spec.sampling_seed)
    cases = []
    for combo in itertools.product(*[f.values for f in grid]) if grid else [()]:
        for _ in range(spec.draws if rand else 1):
            vals = {f.name: v for f, v in zip(grid, combo)}
            vals |= {f.name: _draw(rng, f.draw) for f in rand}
            cases.append({"factors": vals, "index": len(cases)})
    return cases


def materialise(spec: CampaignSpec, values: dict) -> dict:
    """The flight of one case: ``{"scenario": dict, "seed", "controller", "aero", "airframe_overrides"}``."""
    scen = copy.deepcopy(spec.template)
    if spec.duration_s is not None:
        scen["duration_s"] = spec.duration_s
    flight = {"seed": int(scen.get("seed", 1)), "controller": None, "aero": scen.get("aero"), "airframe_overrides": {}}
    for f in spec.factors:
        v = values[f.name]
        if f.sets.startswith("event."):
            _, n, key = f.sets.split(".", 2)
            ev = scen["event"][int(n) - 1]
            ev[key] = ev[key] * v if f.mode == "scale" else v
        elif f.sets.startswith("wind."):
            w = scen.setdefault("wind", {})
            key = f.sets.split(".", 1)[1]
            w[key] = w.get(key, 0.0) * v if f.mode == "scale" else v
        elif f.sets == "duration_s":
            scen["duration_s"] = float(v)
        elif f.sets == "seed":
            flight["seed"] = int(v)
        elif f.sets in ("controller", "aero"):
            flight[f.sets] = str(v)
        else:  # airframe.SECTION.KEY
            flight["airframe_overrides"][f.sets.split(".", 1)[1]] = (f.mode, v)
    scen["seed"] = flight["seed"]
    flight["scenario"] = scen
    return flight


def case_id(spec: CampaignSpec, flight: dict) -> str:
    """16 hex digits of the SHA-256 of everything that defines the flight (airframe, scenario, seed,
    controller file contents, aerodynamics, plant perturbations, kept metrics and report setting)."""
    ctl = flight.get("controller")
    ctl_hash = hashlib.sha256(Path(ctl).read_bytes()).hexdigest() if ctl and Path(ctl).is_file() else ctl
    key = {"airframe": spec.airframe, "scenario": flight["scenario"], "seed": flight["seed"], "controller": ctl_hash,
           "aero": flight.get("aero"), "overrides": flight.get("airframe_overrides", {}), "engine": spec.engine}
    blob = json.dumps(key, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def toml_dumps(data: dict) -> str:
    """TOML text of a scenario or airframe dict (tables, arrays of tables, strings, numbers, booleans and
    lists of them): enough for the files this project writes; read back with tomllib."""
    lines: list[str] = []

    def val(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, np.integer)):
            return str(int(v))
        if isinstance(v, (float, np.floating)):
            x = float(v)
            if not math.isfinite(x):
                raise ValueError(f"non-finite number {x} cannot be written to TOML here")
            return repr(x)
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(val(x) for x in v) + "]"
        raise TypeError(f"cannot write {type(v).__name__} to TOML")

    def table(d: dict, prefix: str) -> None:
        for k, v in d.items():
            if not isinstance(v, dict) and not (isinstance(v, list) and v and all(isinstance(x, dict) for x in v)):
                lines.append(f"{k} = {val(v)}")
        for k, v in d.items():
            name = f"{prefix}.{k}" if prefix else k
            if isinstance(v, dict):
                lines.append(f"\n[{name}]")
                table(v, name)
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                for item in v:
                    lines.append(f"\n[[{name}]]")
                    table(item, name)

    table(data, "")
    return "\n".join(lines).lstrip("\n") + "\n"
