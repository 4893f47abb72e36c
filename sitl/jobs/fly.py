"""``mba fly``: a whole flight, headless: SITL and autopilot as two processes, a scripted ground station.

1. The SITL (``mba sitl``) and the autopilot (``mba autopilot``) start as child processes on free UDP
   ports of 127.0.0.1, with a per-run link key (``--link-key``: a 0600 file in a private temporary
   folder, removed at the end; :mod:`autopilot.interface.link_key`) that authenticates their link and the
   SITL's control port (``fp.link_token`` for a test that sends events), in lockstep by default (deterministic, as fast as they go). ``--speedup X``
   paces the SITL at X times real time (the autopilot answers every frame on the frame's clock);
   ``--realtime`` runs both on the wall clock at 1x and also opens the standard ground-station ports
   (the autopilot sends to 14550 and listens on 14540) so MAVProxy or QGroundControl can join.
2. A scripted ground station (:mod:`sitl.jobs.autotest`) waits for the vehicle to be ready, then flies the
   scenario's ground-station commands at their simulated times (a heading change, an altitude change,
   a pitch step ...), or uploads a QGC WPL mission and flies it in AUTO.
3. When the SITL has flown the duration it exits; the autopilot is stopped by its PID; both are
   bounded in time and killed if they do not stop.
   While it flies, a progress bar (tqdm, on stderr) shows the simulated time against the duration, the
   speed (simulated seconds per wall second) and the ETA, and the scripted commands done; each command
   is printed as it is sent with its answer.
4. The run folder gets ``truth.h5`` (ground truth at the physics rate, streamed: sitl.executive.truthlog), ``autopilot.tlog`` (every
   ground-station message, readable by ``mavlogdump.py``), ``gcs.json`` (the commands as flown, with
   their simulated times), the processes' logs, ``summary.json`` and the report (sitl.jobs.report).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from autopilot.interface.airframe import airframes_dir, load_airframe
from autopilot.interface.atomic import atomic_write
from autopilot.interface.channels import channel_names
from autopilot.interface.link_key import write_link_key
from sitl.jobs.holds import SitlHolds

TRUTH_FILE = "truth.h5"
"""The truth log of a run folder (streamed HDF5, :mod:`sitl.executive.truthlog`; readable while flying)."""
DEMO_SCENARIO = "demo"
"""The scenario flown when ``mba fly`` gets neither --mission nor --scenario."""
ENGINES = ("processes", "inprocess")
"""How a flight runs: the SITL and the autopilot as two processes with a scripted ground station, or in
one process over the same wire, without a ground station (:mod:`sitl.jobs.inprocess`)."""


@dataclass
class FlownCommand:
    """A ground-station command as it was flown: scheduled and acknowledged simulated times (s)."""

    type: str
    value: float
    t_planned_s: float
    t_sent_s: float
    t_ack_s: float
    result: str


class Progress:
    """A tqdm bar on simulated time (s) read from the ground station's clock by a background thread every
    ``period_s`` of wall time, with the commands done as its postfix; ``note`` prints a line above it.
    ``enabled`` False: silent (``--json``)."""

    def __init__(self, duration_s: float, n_commands: int, enabled: bool = True, period_s: float = 0.5):
        import threading

        from tqdm import tqdm

        self.n_commands, self.done, self.enabled = n_commands, 0, enabled
        self.bar = tqdm(total=round(float(duration_s), 1), unit="sim s", disable=not enabled, leave=True,
                        mininterval=period_s if sys.stderr.isatty() else 10.0, dynamic_ncols=True,
                        bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} sim s [{elapsed}<{remaining}, "
                                   "{rate_fmt}]{postfix}")
        self._clock = lambda: 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(period_s,), daemon=True, name="mba-fly-progress")
        self._postfix()

    def _postfix(self) -> None:
        if self.n_commands:
            self.bar.set_postfix_str(f"commands {self.done}/{self.n_commands}", refresh=False)

    def start(self, clock) -> "Progress":
        """Follow ``clock()`` (simulated s) from now on."""
        self._clock = clock
        self._thread.start()
        return self

    def _run(self, period_s: float) -> None:
        while not self._stop.wait(period_s):
            self._update()

    def _update(self) -> None:
        t = min(float(self._clock()), float(self.bar.total))
        if t > self.bar.n:
            self.bar.update(round(t - self.bar.n, 1))

    def command(self, text: str) -> None:
        """One scripted command sent and answered: printed above the bar, counted."""
        self.done += 1
        self._postfix()
        self.note(f"mba fly: {text}")

    def note(self, text: str) -> None:
        if self.enabled:
            self.bar.write(text, file=sys.stderr)

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        self._update()
        self.bar.close()


def scenarios_dir() -> Path:
    """params/scenarios of the project (next to params/airframes)."""
    return airframes_dir().parent / "scenarios"


def scenario_path(name: str) -> Path:
    """``S1`` ... ``S5`` or ``demo`` from params/scenarios, or a path to a scenario TOML file."""
    p = Path(name)
    if p.suffix == ".toml" and p.is_file():
        return p
    cand = scenarios_dir() / f"{name}.toml"
    if not cand.is_file():
        have = sorted(x.stem for x in (scenarios_dir()).glob("*.toml"))
        raise FileNotFoundError(f"scenario {name!r}: no {cand} (have: {', '.join(have)})")
    return cand


def free_udp_ports(k: int) -> list[int]:
    """``k`` distinct UDP ports of 127.0.0.1 free right now (bound to port 0 together, then released)."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(k)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def stop_process(proc: subprocess.Popen, timeout_s: float = 10.0) -> int:
    """SIGTERM ``proc`` (by its PID), wait up to ``timeout_s``, then SIGKILL; returns its exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout_s)
    return proc.returncode


class FlightProcesses:
    """SITL and autopilot as child processes with a scripted ground station: a context manager.

    ``with FlightProcesses(...) as fp:`` starts both (free 127.0.0.1 ports), ``fp.gcs`` is the
    :class:`sitl.jobs.autotest.GroundStation` on the autopilot's ground-station port; leaving the block waits
    for the SITL to finish its duration (``wait=True``) or not, then stops both by PID (bounded, killed
    if they do not stop) and closes the ground station. ``fp.sitl_exit``, ``fp.autopilot_exit`` and
    ``fp.autopilot_stats`` (its final JSON) are set on exit. ``extra_autopilot_args`` and ``params`` (a
    ``.parm`` file) pass through to ``mba autopilot``.
    """

    def __init__(self, airframe: str, run_dir: Path, duration_s: float, *, scenario_file: Path | None = None,
                 realtime: bool = False, speedup: float | None = None, seed: int = 1, truth_log: bool = True,
                 extra_autopilot_args=(), wait: bool = True, aero: str | None = None,
                 plant_airframe: str | None = None, pipelined: bool = False, holds_at=()):
        from sitl.jobs.autotest import GroundStation

        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.duration_s, self.wait_for_sitl = float(duration_s), wait
        p_sitl, p_ap, p_ctl, p_gcs = free_udp_ports(4)
        self.control_port = p_ctl
        self._key_dir = tempfile.mkdtemp(prefix="mba-link-")  # mode 0700
        key = Path(self._key_dir) / "link.key"
        self.link_token = write_link_key(key)
        py = [sys.executable, "-m", "sitl"]
        self.sitl_cmd = py + ["sitl", "--airframe", str(plant_airframe or airframe), "--bind", f"127.0.0.1:{p_sitl}", "--autopilot",
                              f"127.0.0.1:{p_ap}", "--control-port", str(p_ctl), "--duration", f"{duration_s:g}",
                              "--seed", str(seed), "--timeout", "30", "--link-key", str(key)]
        if truth_log:
            self.sitl_cmd += ["--log", str(self.run_dir / TRUTH_FILE)]
        self.sitl_cmd += ["--realtime", "--speedup", f"{speedup or 1.0:g}"] if realtime or speedup else ["--lockstep"]
        if pipelined:
            if realtime or speedup:
                raise ValueError("a pipelined lockstep is a lockstep: no --realtime or --speedup")
            self.sitl_cmd += ["--pipelined"]
        if scenario_file:
            self.sitl_cmd += ["--scenario", str(scenario_file)]
        if aero:
            self.sitl_cmd += ["--aero", aero]
        self.ap_cmd = py + ["autopilot", "--airframe", airframe, "--sitl", f"127.0.0.1:{p_sitl}", "--bind",
                            f"127.0.0.1:{p_ap}", "--gcs", f"udpout:127.0.0.1:{p_gcs}", "--tlog",
                            str(self.run_dir / "autopilot.tlog"), "--state-dir", str(self.run_dir / "state"),
                            "--json", "--timeout", "30", "--link-key", str(key), *extra_autopilot_args]
        if realtime:  # --speedup X: the SITL paces, the autopilot answers every frame on the frame's clock
            self.ap_cmd += ["--realtime", "--gcs", "udpout:127.0.0.1:14550", "--gcs", "udpin:127.0.0.1:14540"]
        self.gcs = GroundStation(f"udpin:127.0.0.1:{p_gcs}", wall_timeout_s=max(120.0, 4 * duration_s))
        self.holds = None if realtime or speedup else SitlHolds(p_ctl, self.link_token)
        """Lockstep breakpoints on the SITL's control port (:mod:`sitl.jobs.holds`); None in real time.
        ``holds_at``: hold times (s) set on the SITL's command line (lockstep), for holds too early in the
        flight to be requested over the control port in time."""
        if self.holds is not None:
            self.sitl_cmd += [a for t in holds_at for a in ("--hold", f"{float(t):g}@{self.holds.ack_port}")]
        self.sitl = self.autopilot = None
        self.sitl_exit = self.autopilot_exit = None
        self.autopilot_stats: dict = {}

    def __enter__(self) -> "FlightProcesses":
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self._logs = {k: open(self.run_dir / f"{k}.log", "w") for k in ("sitl", "autopilot")}
        self.t_wall0 = time.monotonic()
        self.autopilot = subprocess.Popen(self.ap_cmd, stdout=subprocess.PIPE, stderr=self._logs["autopilot"],
                                          env=env, text=True)
        self.sitl = subprocess.Popen(self.sitl_cmd, stdout=self._logs["sitl"], stderr=subprocess.STDOUT, env=env)
        self.gcs.alive = lambda: self.sitl.poll() is None
        return self

    def __exit__(self, *exc) -> None:
        try:
            if self.wait_for_sitl and exc[0] is None:
                while self.sitl.poll() is None and time.monotonic() - self.t_wall0 < max(600.0, 10 * self.duration_s):
                    self.gcs.pump(0.2)
        finally:
            self.sitl_exit = stop_process(self.sitl)
            out, self.autopilot_exit = _stop_and_read(self.autopilot)
            self.autopilot_stats = _last_json(out)
            self.gcs.close()
            if self.holds is not None:
                self.holds.close()
            shutil.rmtree(self._key_dir, ignore_errors=True)
            for f in self._logs.values():
                f.close()
            self.wall_s = time.monotonic() - self.t_wall0


def fly(airframe: str = "hale10", *, scenario: str | None = None, mission: str | None = None,
        out: str | None = None, realtime: bool = False, speedup: float | None = None, seed: int = 1,
        duration_s: float | None = None, report: bool = True, controller: str | None = None, aero: str | None = None,
        plant_airframe: str | None = None, engine: str = "processes", log=print, show_progress: bool = False,
        pipelined: bool = False) -> dict:
    """Fly one scenario or mission; returns the summary (also written to ``out/summary.json``; ``run_dir`` and
    ``report`` absolute). ``show_progress``: the progress bar on stderr (:class:`Progress`).
    ``engine``: one of :data:`ENGINES` ('inprocess': lockstep, no mission and no ground-station commands).
    ``controller``: a controller file for the autopilot (default params/controllers/AIRFRAME.npz); ``aero``:
    the plant's aerodynamic model ('linear' | 'polar'; default the scenario's, else the airframe's);
    ``plant_airframe``: an airframe file for the SITL only (a perturbed plant; the autopilot keeps ``airframe``);
    ``pipelined``: the SITL's pipelined lockstep (one frame of command delay; processes engine, lockstep only)."""
    from sitl.jobs import report as rep
    from sitl.executive.scenario import load_scenario

    from autopilot.interface.argtypes import UsageError

    if engine not in ENGINES:
        raise UsageError(f"engine {engine!r}: one of {', '.join(ENGINES)}")
    af = load_airframe(airframe)
    check_inputs(af, mission=mission, controller=controller)
    scen_file = scenario_path(scenario or DEMO_SCENARIO) if mission is None or scenario else None
    commands = rep.load_commands(scen_file) if scen_file else []
    scen_name = scen_file.stem if scen_file else Path(mission).stem
    scen = load_scenario(scen_file, af.n, channel_names(af.n)) if scen_file else None
    duration = duration_s or (scen.duration_s if scen is not None and scen.duration_s else 300.0)
    commands = [c for c in commands if c.t_s < duration]
    run_dir = (Path(out) if out else Path("runs") / f"{af.name}-{scen_name}-{time.strftime('%Y%m%d-%H%M%S')}").resolve()
    flown: list[FlownCommand] = []
    script_error = None
    aero = aero or (scen.aero if scen is not None else None) or af.aero_model
    if pipelined and (realtime or speedup or engine != "processes"):
        raise UsageError("--pipelined is the processes engine's lockstep: no --realtime, --speedup or --engine inprocess")
    if engine == "inprocess":
        if mission or commands or realtime or speedup:
            what = "a mission" if mission else f"{len(commands)} ground-station command(s) of {scen_file}" \
                if commands else "real time"
            raise UsageError(f"the in-process engine flies lockstep without a ground station: {what} needs "
                             "the processes engine")
        from sitl.jobs.inprocess import fly_in_process

        log(f"mba fly: {af.name}, {scen_name}, aerodynamics {aero}, {duration:g} s simulated, lockstep in process; "
            f"run folder {run_dir}")
        flight = fly_in_process(airframe, run_dir, duration, scenario_file=scen_file, seed=seed, aero=aero,
                                plant_airframe=plant_airframe, controller=controller,
                                truth_log=str(run_dir / TRUTH_FILE))
    else:
        flight = _fly_processes(airframe, run_dir, duration, af=af, scen_file=scen_file, scen_name=scen_name,
                                commands=commands, mission=mission, realtime=realtime, speedup=speedup, seed=seed,
                                controller=controller, aero=aero, plant_airframe=plant_airframe, log=log,
                                show_progress=show_progress, pipelined=pipelined)
        flown, script_error = flight["flown"], flight["script_error"]
    if report and show_progress:
        log("mba fly: writing the report (metrics and plots) ...")
    with atomic_write(run_dir / "gcs.json", "w") as fh:
        json.dump([asdict(c) for c in flown], fh, indent=1)
    wall_s = flight["wall_s"]
    summary = {"run_dir": str(run_dir), "airframe": af.name, "scenario": scen_name, "aero": aero, "duration_s": duration,
               "engine": engine, "wall_s": wall_s, "speed_x_realtime": duration / wall_s if wall_s > 0 else math.nan,
               "sitl_exit": flight["sitl_exit"], "autopilot_exit": flight["autopilot_exit"],
               "script_error": script_error, "autopilot": flight["autopilot"], "statustext": flight["statustext"][-50:],
               **departure_summary(run_dir / TRUTH_FILE, flight["statustext"])}
    recorded = _truth_rows(run_dir / TRUTH_FILE)
    if report and recorded == 0:
        log(f"mba fly: nothing was flown (the truth log has no samples): no report; see {run_dir / 'sitl.log'} "
            f"and {run_dir / 'autopilot.log'}")
    if report and recorded:
        if scen_file:
            shutil.copyfile(scen_file, run_dir / "scenario.toml")
        as_flown = [dataclasses.replace(c, t_s=f.t_sent_s) for c, f in zip(sorted(commands, key=lambda c: c.t_s), flown)]
        summary["metrics"] = rep.write_report(run_dir, run_dir / TRUTH_FILE, as_flown, af,
                                              paper_reference=rep.scenario_id(scen_file) if scen_file else None,
                                              title=f"{af.name} {scen_name}")
        summary["report"] = str(run_dir / "report.md")
        summary["verdict"] = summary["metrics"].get("verdict")
    with atomic_write(run_dir / "summary.json", "w") as fh:
        json.dump(summary, fh, indent=1, default=_jsonable)
    return summary


def _truth_rows(path: Path) -> int:
    """Samples in the truth log at ``path`` (0 when it is missing or empty)."""
    if not path.is_file():
        return 0
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return int(f["t_s"].shape[0]) if "t_s" in f else 0
    except OSError:
        return 0


def _fly_processes(airframe: str, run_dir: Path, duration: float, *, af, scen_file, scen_name, commands, mission,
                   realtime, speedup, seed, controller, aero, plant_airframe, log, show_progress,
                   pipelined=False) -> dict:
    """The flight on the two processes with the scripted ground station (:class:`FlightProcesses`): what
    :func:`fly` summarises (``flown`` commands, ``script_error``, exits, statistics, STATUSTEXTs, ``wall_s``)."""
    flown: list[FlownCommand] = []
    script_error = None
    fp = FlightProcesses(airframe, run_dir, duration, scenario_file=scen_file, realtime=realtime, speedup=speedup,
                         seed=seed, extra_autopilot_args=("--controller", str(controller)) if controller else (),
                         aero=aero, plant_airframe=plant_airframe, pipelined=pipelined,
                         holds_at=(MISSION_HOLD_S,) if mission else ())
    progress = Progress(duration, len(commands) + (1 if mission else 0), enabled=show_progress)
    try:
        with fp:
            log(f"mba fly: {af.name}, {scen_name}, aerodynamics {aero}, {duration:g} s simulated, "
                f"{'real time' if realtime else f'paced x{speedup:g}' if speedup else 'lockstep'}; SITL pid "
                f"{fp.sitl.pid}, autopilot pid {fp.autopilot.pid}; run folder {run_dir}")
            progress.start(lambda: fp.gcs.sim_time_s)
            try:
                fp.gcs.wait_heartbeat(timeout_s=120.0)
                if mission and fp.holds is not None:  # lockstep: uploaded in a hold, AUTO engaged when ready
                    flown += _fly_mission_held(fp.gcs, mission, fp.holds, progress.command)
                fp.gcs.wait_ready(timeout_s=120.0)
                progress.note(f"mba fly: vehicle ready at {fp.gcs.sim_time_s:.1f} s (armed, in its initial mode)")
                if mission and fp.holds is None:
                    flown += _fly_mission(fp.gcs, mission, progress.command)
                flown += _fly_commands(fp.gcs, commands, progress.command, holds=fp.holds)
            except AssertionError as exc:  # WaitTimeout / CommandRefused: the script failed; the flight is kept
                script_error = str(exc)
                progress.note(f"mba fly: script: {exc}")
    finally:
        progress.close()
    return {"flown": flown, "script_error": script_error, "wall_s": fp.wall_s, "sitl_exit": fp.sitl_exit,
            "autopilot_exit": fp.autopilot_exit, "autopilot": fp.autopilot_stats, "statustext": fp.gcs.statustexts}


def departure_summary(truth_path: Path, statustexts) -> dict:
    """``departed``, ``departure_time_s``, ``departure_reason`` (the SITL's one-line text) and
    ``departure_joint`` of a run, from the truth log's departure record (sitl.executive.departure), else
    from the SITL's STATUSTEXT the autopilot relayed ("SITL: DEPARTURE T s REASON [JOINT]")."""
    from sitl.executive.truthlog import read_departure

    dep = read_departure(truth_path) if truth_path.is_file() else None
    if dep is None:
        said = [t for t in statustexts if t.startswith("SITL: DEPARTURE")]
        if said:
            words = said[0].split()
            dep = {"t_s": float(words[2].rstrip("s")), "text": said[0], "joint": " ".join(words[4:]) or None}
    if dep is None:
        return {"departed": False, "departure_time_s": None, "departure_reason": None, "departure_joint": None}
    return {"departed": True, "departure_time_s": dep["t_s"], "departure_reason": dep["text"],
            "departure_joint": dep.get("joint")}


def check_inputs(af, *, mission: str | None = None, controller: str | None = None) -> None:
    """Parse the mission and the controller file before any process starts: MissionError (file:line:
    reason) or ControllerFileError / ControllerMismatch (file and fault), the messages the autopilot would
    give much later."""
    from autopilot.interface.controller_file import controllers_dir, load_controller
    from autopilot.mission import Mission

    if mission is not None:
        Mission.read_wpl(mission)
    load_controller(controller or controllers_dir() / f"{af.name}.npz", af.config_hash, af.name)


def _jsonable(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return str(x)


def _stop_and_read(proc) -> tuple[str, int]:
    stop_process(proc)
    out = proc.stdout.read() if proc.stdout else ""
    return out, proc.returncode


def _last_json(text: str) -> dict:
    for line in reversed((text or "").splitlines()):
        try:
            return json.loads(line)
        except ValueError:
            continue
    return {}


def _fly_commands(gcs, commands, done=lambda text: None, holds=None) -> list[FlownCommand]:
    """Each scenario command (sitl.jobs.report.Command, SI) at its simulated time; relative heading and altitude
    changes add to the target in force (at first: the heading and altitude the vehicle holds when ready, or
    in lockstep when the first command is flown). ``done(text)`` is told each command as flown.

    ``holds`` (:class:`sitl.jobs.holds.SitlHolds`, lockstep): the SITL is held at each command's time while
    it is sent, so that the command acts in the loop of the first frame at or after that time on every run
    (the same seed gives the same truth log on an idle or a loaded machine); without, the command is sent
    when telemetry shows its time and lands a few frames later, depending on the wall-clock timing."""
    out = []
    commands = sorted(commands, key=lambda c: c.t_s)
    if holds is not None:
        for c in commands:
            holds.request(c.t_s)
    hdg = alt = None
    for c in commands:
        with holds.held(c.t_s, gcs) if holds is not None else contextlib.nullcontext() as held:
            if holds is None:
                gcs.wait(f"simulated time {c.t_s:g} s", lambda g, t=c.t_s: g.sim_time_s >= t, timeout_s=c.t_s + 60.0)
            if hdg is None:
                hdg, alt = math.radians(gcs.heading_deg()), gcs.altitude_m()
            t_sent = gcs.sim_time_s if held is None else held
            if c.type == "heading":
                hdg = (hdg + c.value if c.relative else c.value) % (2 * math.pi)
                gcs.change_heading(math.degrees(hdg))
            elif c.type == "altitude":
                alt = alt + c.value if c.relative else c.value
                gcs.change_altitude(alt)
            elif c.type == "speed":
                gcs.change_speed(c.value)
            elif c.type == "pitch_step":  # the mode change is seen in a heartbeat, after the release
                gcs.pitch_step(math.degrees(c.value), side=c.side, wait=holds is None)
            else:
                raise ValueError(f"unknown command type {c.type!r}")
        if c.type == "pitch_step" and holds is not None:
            gcs.wait_mode("FBWA")
        t_ack = max(gcs.sim_time_s, t_sent)  # held: telemetry last showed a frame before the held one
        out.append(FlownCommand(c.type, c.value, c.t_s, t_sent, t_ack, "ACCEPTED"))
        done(f"{c.describe()}: sent at {t_sent:.1f} s, accepted at {t_ack:.1f} s")
    return out


MISSION_HOLD_S = 5.0
"""Lockstep ``mba fly --mission``: the simulation time (s) of the hold in which the mission is uploaded; before
the estimate can be ready (EKF_SETTLE_S, 10 s by default, after the first valid estimate)."""


def _fly_mission_held(gcs, path: str, holds, done=lambda text: None) -> list[FlownCommand]:
    """Lockstep: the SITL held at MISSION_HOLD_S while the mission is uploaded and INITIAL_MODE set to AUTO,
    so the vehicle engages AUTO by itself in the loop where its estimate becomes ready, on every run (without
    the hold the upload and the mode change land on whichever frame the wall clock gives). A hold reached
    late (the vehicle already armed then) commands AUTO inside the hold instead."""
    from autopilot.interface.mavlink import dialect as d
    from autopilot.mission import Mission
    from sitl.jobs.autotest import MODES, CommandRefused

    m = Mission.read_wpl(path)
    with holds.held(MISSION_HOLD_S, gcs) as t_held:  # set on the SITL's command line (FlightProcesses)
        gcs.upload_mission(list(m.items))
        hb = gcs.last.get("HEARTBEAT")
        if hb is not None and hb.base_mode & d.MAV_MODE_FLAG_SAFETY_ARMED:
            gcs.run_cmd(d.MAV_CMD_DO_SET_MODE, d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODES["AUTO"])
        elif abs(gcs.set_parameter("INITIAL_MODE", MODES["AUTO"]) - MODES["AUTO"]) > 0.5:
            raise CommandRefused(f"INITIAL_MODE {MODES['AUTO']} refused; last STATUSTEXT: {gcs.statustexts[-1:] or '-'}")
    gcs.wait_mode("AUTO", timeout_s=120.0)
    done(f"t = {t_held:.1f} s (held): mission of {len(m.items)} items uploaded, AUTO at ready ({gcs.sim_time_s:.1f} s)")
    return [FlownCommand("mission", float(len(m.items)), MISSION_HOLD_S, t_held, gcs.sim_time_s, "ACCEPTED")]


def _fly_mission(gcs, path: str, done=lambda text: None) -> list[FlownCommand]:
    from autopilot.mission import Mission

    m = Mission.read_wpl(path)
    gcs.upload_mission(list(m.items))
    t = gcs.sim_time_s
    gcs.change_mode("AUTO")
    done(f"t = {t:.1f} s: mission of {len(m.items)} items uploaded, AUTO")
    return [FlownCommand("mission", float(len(m.items)), t, t, gcs.sim_time_s, "ACCEPTED")]


def case_arguments(case_dir) -> dict:
    """The ``fly`` keywords of a campaign case folder (``DIR/cases/CASE_ID``, see sitl.jobs.campaign.case)."""
    case_dir = Path(case_dir)
    try:
        c = json.loads((case_dir / "case.json").read_text())
    except (OSError, ValueError) as exc:
        raise FileNotFoundError(f"{case_dir}: not a campaign case folder (case.json: {exc})") from None
    f = c["flight"]
    plant = case_dir / "plant_airframe.toml"
    return {"airframe": c["airframe"], "scenario": str(case_dir / "scenario.toml"), "seed": int(f["seed"]),
            "controller": f.get("controller"), "aero": f.get("aero"),
            "plant_airframe": str(plant) if plant.is_file() else None}


def main_from_args(args) -> int:
    kw = {"airframe": args.airframe, "scenario": args.scenario, "seed": args.seed, "controller": args.controller,
          "aero": args.aero}
    if getattr(args, "case", None):
        kw = case_arguments(args.case)
        kw["aero"] = args.aero or kw["aero"]
        args.out = args.out or str(Path(args.case) / f"refly-{time.strftime('%Y%m%d-%H%M%S')}")
    s = fly(kw.pop("airframe"), mission=args.mission, out=args.out, realtime=args.realtime, speedup=args.speedup,
            duration_s=args.duration, engine=args.engine, log=(lambda s: None) if args.json else print,
            show_progress=not args.json, pipelined=args.pipelined, **kw)
    if args.json:
        print(json.dumps(s, default=_jsonable))
    else:
        m = s.get("metrics", {})
        keys = ("final_heading_error_deg", "final_altitude_error_m", "max_bank_difference_any_deg",
                "max_yaw_rate_deg_s", "max_local_airspeed_drop_m_s", "max_cl_over_clmax", "time_thrust_saturated_s")
        if m:
            print("mba fly: " + ", ".join(f"{k} {m[k]:.3g}" for k in keys if isinstance(m.get(k), (int, float))))
        if s["departed"]:
            print(f"mba fly: DEPARTED at {s['departure_time_s']:g} s of {s['duration_s']:g}: {s['departure_reason']}")
        flown = f"{s['departure_time_s']:g} of {s['duration_s']:g}" if s["departed"] else f"{s['duration_s']:g}"
        print(f"mba fly: flew {flown} s in {s['wall_s']:.1f} s ({s['speed_x_realtime']:.1f}x real time)"
              + (f"; script error: {s['script_error']}" if s["script_error"] else ""))
        if "report" in s:
            print(f"report: {s['report']} (plots and summary.json in {s['run_dir']})")
        if s.get("verdict"):
            print(f"mba fly: verdict {s['verdict']}")
    # a departure ends the run early (the script's later commands are not flown): a result, not a failure
    return 0 if (s["script_error"] is None or s["departed"]) and s["sitl_exit"] == 0 else 1


def add_arguments(p) -> None:
    from autopilot.interface import argtypes as at

    src = p.add_mutually_exclusive_group()
    src.add_argument("--mission", help="QGC WPL 110 mission file to fly in AUTO")
    src.add_argument("--scenario", help="S1 ... S5, demo, or a scenario TOML file")
    src.add_argument("--case", help="re-fly a campaign case folder (DIR/cases/CASE_ID) with its report")
    pace = p.add_mutually_exclusive_group()
    pace.add_argument("--speedup", type=at.speedup,
                      help=f"pace the SITL at this multiple of real time (> 0, <= {at.MAX_SPEEDUP:g})")
    pace.add_argument("--realtime", action="store_true", help="1x wall clock; ground-station ports 14550/14540 open")
    p.add_argument("--pipelined", action="store_true", help="the SITL's pipelined lockstep: the plant steps while "
                   "the autopilot computes, its commands act one frame later (mba sitl --pipelined)")
    p.add_argument("--out", help="run folder (default runs/AIRFRAME-SCENARIO-TIME)")
    p.add_argument("--seed", type=at.int_at_least(0), default=1, help="random seed of sensors and turbulence")
    p.add_argument("--duration", type=at.positive, help="simulated seconds (default: the scenario's)")
    p.add_argument("--controller", help="controller file for the autopilot (default params/controllers/AIRFRAME.npz)")
    p.add_argument("--engine", choices=ENGINES, default="processes",
                   help="processes: SITL and autopilot as two processes with the scripted ground station (default); "
                        "inprocess: both in this process over the same wire, no ground station (sitl.jobs.inprocess)")
