"""The ``mba`` command: one entry point, one subcommand per job."""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def _airframe(args):
    from autopilot.interface.airframe import load_airframe, with_aero

    return with_aero(load_airframe(args.airframe), getattr(args, "aero", None))


def _bench(args) -> int:
    from sitl.jobs import bench

    return bench.run(args.what, args.json, args.airframe)


def _aero(args) -> int:
    from sitl.analysis.coefficients import format_coefficients, rigid_coefficients

    r = rigid_coefficients(_airframe(args), np.radians(args.alpha), np.radians(args.beta))
    print(json.dumps(r) if args.json else format_coefficients(r))
    return 0


def _trim(args) -> int:
    from sitl.analysis.trim import format_trim_table, trim

    t = trim(_airframe(args))
    print(json.dumps(t.as_dict()) if args.json else format_trim_table(t))
    return 0


def _linearize(args) -> int:
    from sitl.analysis.linearize import eigen_summary, linearize, save_npz

    lm = linearize(_airframe(args))
    if args.out:
        save_npz(lm, args.out)
    e = lm.eigenvalues
    summary = {"states": list(lm.reduced.state_labels), "inputs": list(lm.reduced.input_labels),
               "outputs": list(lm.reduced.output_labels),
               "eigenvalues": [[float(x.real), float(x.imag)] for x in e], **eigen_summary(e),
               "full_states": list(lm.full.state_labels)}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{args.airframe}: {lm.reduced.nstates} states (+{lm.full.nstates - lm.reduced.nstates} navigation), "
              f"{lm.reduced.ninputs} inputs, {lm.reduced.noutputs} outputs")
        print({k: v for k, v in summary.items() if k.startswith("n_")})
        if args.out:
            print(f"written {args.out}")
    return 0


def _modes(args) -> int:
    from sitl.analysis.linearize import eigen_summary, linearize
    from sitl.analysis.modal import analyse, format_mode_table, plot_modes

    af = _airframe(args)
    lm = linearize(af)
    modes = analyse(lm.reduced.A, list(lm.reduced.state_labels), af.n, af.root_index, af.design_point.airspeed_m_s)
    files = plot_modes(modes, lm.eigenvalues, args.plot, af.name) if args.plot else []
    if args.json:
        print(json.dumps({"modes": [m.as_dict() for m in modes], **eigen_summary(lm.eigenvalues), "plots": files}))
    else:
        print(format_mode_table(modes))
        print(eigen_summary(lm.eigenvalues))
        if files:
            print(f"{len(files)} plots in {args.plot}")
    return 0


def _fly(args) -> int:
    from sitl.jobs.fly import main_from_args

    return main_from_args(args)


def _sitl(args) -> int:
    from sitl.executive.process import main_from_args

    return main_from_args(args)


def _autopilot(args) -> int:
    from autopilot.process import main_from_args

    return main_from_args(args)


def _design(args) -> int:
    from pathlib import Path

    from sitl.design.pipeline import run_design

    af = _airframe(args)
    out = Path(args.out or f"design_{af.name}")
    args.gamma_factor = args.gamma_factor or None
    from sitl.jobs.campaign.engine import dask_mapper

    with dask_mapper(args.workers, args.scheduler) as mapper:
        summary = run_design(af, out, n_points=args.points, n_models=args.models, a_reading=args.a_reading,
                             gamma_factor=args.gamma_factor, progress=not args.json, export=not args.no_export,
                             export_dir=Path(args.export_dir) if args.export_dir else None,
                             envelope=args.envelope or bool(args.workers or args.scheduler),
                             differential_thrust=args.differential_thrust,
                             gust_front=None if args.gusts is None else args.gusts == "front",
                             mapper=mapper,
                             log=(lambda s: None) if args.json else print)
    if args.json:
        print(json.dumps(summary))
    else:
        keys = ("gamma", "full_order", "reduced_order", "robust_peak", "closed_loop_max_real", "uncertain_A",
                "uncertain_B", "samples", "bank_gain", "disk_margin_input", "disk_margin_input_frequency_rad_s",
                "disk_margin_input_direction", "disk_margin_output", "disk_margin_output_frequency_rad_s",
                "disk_margin_output_direction")
        print({k: summary.get(k) for k in keys})
        print(f"report in {out}/ (summary.json and PNG plots)")
    return 0


def _campaign(args) -> int:
    from sitl.jobs.campaign import run_campaign

    s = run_campaign(args.spec, args.out, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                     engine=args.engine, progress=not args.json, log=(lambda s: None) if args.json else print)
    if args.json:
        print(json.dumps(s))
    else:
        print(f"mba campaign: {s['cases']} cases ({s['flown']} flown, {s['skipped']} resumed): {s['passed']} passed, "
              f"{s['failed']} failed ({s['departed']} departed, {s['errors']} errors) in {s['wall_s']:.0f} s")
        print(f"results: {s['results']}\nreport: {s['report']}")
    return 0


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (``mba CMD: error: ...``) and exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _gamma_factor(text: str) -> float:
    from autopilot.interface.argtypes import finite

    value = finite(text)
    if value != 0.0 and value < 1.0:
        raise argparse.ArgumentTypeError(f"{text}: must be 0 (the optimal gamma) or >= 1")
    return value


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``mba`` parser. With ``command`` given, only that subcommand gets its arguments (the others are
    listed by name): building ``sitl``'s, ``autopilot``'s or ``design``'s imports their modules, and a
    process of one should not pay for importing the others (seconds of start-up per process)."""
    from autopilot.interface import argtypes as at

    p = _Parser(prog="mba", description="Multi-Body HALE aircraft SITL, autopilot and design tools")
    sub = p.add_subparsers(dest="command", required=True)

    def wanted(name: str) -> bool:
        return command is None or command == name

    def cmd(name, func, help_):
        s = sub.add_parser(name, help=help_)
        if not wanted(name):
            return None
        s.add_argument("--airframe", default="hale10", help="airframe name in params/airframes or a TOML path")
        s.add_argument("--json", action="store_true", help="print one JSON object")
        if name != "autopilot":  # a choice of plant model: the flight code has none
            s.add_argument("--aero", choices=["linear", "polar"], default=None,
                           help="aerodynamic model: 'polar' (section polars, stall; the default when the airframe "
                                "names an [airfoil]) or 'linear' (the paper's lattice)")
        s.set_defaults(func=func)
        return s

    if b := cmd("bench", _bench, "benchmarks: print a table (or JSON)"):
        b.add_argument("what", nargs="?", default="all", choices=["plant", "sitl", "scaling", "startup", "autopilot",
                                                                  "closedloop", "design", "flood", "robustness", "all"])
    if a := cmd("aero", _aero, "aerodynamic coefficients of the rigid formation"):
        a.add_argument("--alpha", type=at.angle_deg, required=True, help="angle of attack (deg, -90..90)")
        a.add_argument("--beta", type=at.angle_deg, default=0.0, help="sideslip (deg, -90..90)")
    cmd("trim", _trim, "trim in straight level flight at the design point")
    if lz := cmd("linearize", _linearize, "linear model about trim"):
        lz.add_argument("--out", help="write the model to this .npz file")
    if s := cmd("sitl", _sitl, "run the plant as a SITL process (MAVLink on 127.0.0.1)"):
        from sitl.executive.process import add_arguments

        add_arguments(s)
    if s := cmd("autopilot", _autopilot, "run the flight code on the SITL link"):
        from autopilot.process import add_arguments as add_autopilot_arguments

        add_autopilot_arguments(s)
    if s := cmd("fly", _fly, "fly a scenario or mission headless (SITL + autopilot + scripted GCS) and write a report"):
        from sitl.jobs.fly import add_arguments as add_fly_arguments

        add_fly_arguments(s)
    if ds := cmd("design", _design, "the control-law design pipeline (H-infinity inner loop, outer loops, export)"):
        _design_arguments(ds, at)
    cp = sub.add_parser("campaign", help="many nonlinear flights on a Dask cluster (spec TOML), with a report")
    if wanted("campaign"):
        _campaign_arguments(cp, at)
    if md := cmd("modes", _modes, "modal analysis of the linear model"):
        md.add_argument("--plot", help="folder for the pole map and mode-shape PNGs")
    return p


def _design_arguments(ds: argparse.ArgumentParser, at) -> None:
    ds.add_argument("--out", help="report folder (default design_NAME)")
    ds.add_argument("--points", type=at.int_at_least(2), default=24, help="operating points for the extreme slopes")
    ds.add_argument("--models", type=at.int_at_least(1), default=7210, help="random perturbed models")
    from sitl.design.pipeline import DEFAULT_A_READING

    ds.add_argument("--a-reading", default=DEFAULT_A_READING, choices=["margin", "shaped", "robust", "mixed", "inverse", "as_printed"],
                    help=f"how Eq. 27's A is read (sitl.design.weights; default {DEFAULT_A_READING})")
    ds.add_argument("--gamma-factor", type=_gamma_factor, default=1.2,
                    help="synthesize the central controller at this multiple of the optimal gamma (0: optimal)")
    ds.add_argument("--no-export", action="store_true", help="do not write params/controllers/NAME.npz")
    ds.add_argument("--export-dir", help="write NAME.npz into this folder instead of params/controllers")
    ds.add_argument("--envelope", action="store_true", help="also check the law over re-trimmed operating points "
                                                             "and perturbed airframes (stage 8c)")
    ds.add_argument("--differential-thrust", action="store_true",
                    help="a differential-thrust law input (thrust_diff, N by side) beside the paper's 22 "
                         "(sitl.design.pipeline.DIFFERENTIAL_THRUST)")
    ds.add_argument("--gusts", choices=("front", "uniform"),
                    help="the synthesis plant's gusts: fronts (the tail meets a gust tail arm / V after the wing) or a "
                         "uniform vertical wind per aircraft (default: the airframe's choice, "
                         "sitl.design.weights.AIRFRAME_TUNING: uniform)")
    dwhere = ds.add_mutually_exclusive_group()
    dwhere.add_argument("--workers", type=at.int_at_least(1), help="spread the uncertainty sampling and the envelope "
                                                              "checks over a local Dask cluster of N workers")
    dwhere.add_argument("--scheduler", help="spread them over this Dask scheduler (tcp://HOST:PORT)")


def _campaign_arguments(cp: argparse.ArgumentParser, at) -> None:
    from sitl.jobs.fly import ENGINES

    cp.add_argument("spec", help="campaign spec TOML (sitl/jobs/campaign/spec.py)")
    where = cp.add_mutually_exclusive_group()
    where.add_argument("--workers", type=at.int_at_least(1), help="local Dask workers (default: the number of cores)")
    where.add_argument("--scheduler", help="an existing Dask scheduler, tcp://HOST:PORT")
    cp.add_argument("--out", help="campaign folder (default runs/campaign-SPEC-TIME)")
    cp.add_argument("--resume", action="store_true", help="skip the cases already in DIR/results.parquet")
    cp.add_argument("--engine", choices=ENGINES, default=None,
                    help="how each flight runs (default the spec's [engine] kind, else processes): the two-process "
                         "lockstep stack, or the same flight code in one process over the same wire (faster)")
    cp.add_argument("--json", action="store_true", help="print one JSON object")
    cp.set_defaults(func=_campaign)


def user_errors() -> tuple[type[BaseException], ...]:
    """The exceptions that mean a user mistake (a bad file, value or combination): one line, exit 2."""
    from autopilot.interface.airframe import AirframeError
    from autopilot.interface.argtypes import UsageError
    from autopilot.interface.controller_file import ControllerFileError, ControllerMismatch
    from autopilot.mission import MissionError
    from autopilot.params import ParamError
    from autopilot.gcs.signing import SigningError
    from sitl.executive.scenario import ScenarioError
    from sitl.jobs.campaign.spec import SpecError
    from sitl.jobs.report.commands import CommandError

    return (AirframeError, ScenarioError, CommandError, MissionError, ParamError, ControllerFileError,
            ControllerMismatch, SigningError, UsageError, SpecError, OSError)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = argv[0] if argv and not argv[0].startswith("-") else None
    args = build_parser(command).parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except user_errors() as exc:  # bad input: a clear message, no traceback
        print(f"mba {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
