"""Mission scripting on top of pymavlink, in the style of ArduPilot's autotest.

A :class:`GroundStation` is a pymavlink connection to the autopilot's ground-station port (by default
it listens on udpin:127.0.0.1:14550, where the autopilot sends; the autopilot's answers come back to
it) speaking the project dialect (so MBA_FORMATION_SHAPE and MBA_LOOP_TIMING decode). Every ``wait_*``
takes its timeout in *simulation* seconds, read from the vehicle's own clock (``time_boot_ms`` of its
telemetry), so a script means the same at 1x and at 50x; a wall-clock backstop (``wall_timeout_s``)
ends a wait on a vehicle that has stopped talking. A wait that times out raises :class:`WaitTimeout`
saying what it waited for and what it last saw.

Example::

    with GroundStation() as gcs:
        gcs.wait_heartbeat()
        gcs.wait_ready()
        gcs.change_mode("CRUISE")
        gcs.change_heading(90.0)
        gcs.wait_heading(90.0, accuracy_deg=3.0, timeout_s=400.0)
        gcs.change_altitude(20050.0)
        gcs.wait_altitude(20045.0, 20055.0, timeout_s=600.0)
"""

from __future__ import annotations

import math
import time

from pymavlink import mavutil

from autopilot.interface.mavlink import dialect as d

MODES = {"MANUAL": 0, "FBWA": 5, "CRUISE": 7, "AUTO": 10, "RTL": 11, "LOITER": 12, "GUIDED": 15}
"""Mode names and their custom_mode numbers (ArduPlane's, see autopilot.modes)."""
MODE_NAMES = {v: k for k, v in MODES.items()}
RESULT_NAMES = {v: k for k, v in vars(d).items() if k.startswith("MAV_RESULT_") and isinstance(v, int)}


class WaitTimeout(AssertionError):
    """A ``wait_*`` did not see its condition within the simulated (or wall-clock) timeout."""


class CommandRefused(AssertionError):
    """A command was answered with another result than expected."""


class GroundStation:
    """A scripted ground station (system 255, component MAV_COMP_ID_MISSIONPLANNER)."""

    def __init__(self, url: str = "udpin:127.0.0.1:14550", *, target_system: int = 1, target_component: int = 1,
                 wall_timeout_s: float = 120.0, source_system: int = 255, heartbeat_period_s: float = 1.0):
        if not url.split(":", 1)[-1].startswith("127.0.0.1"):
            raise ValueError(f"{url}: scripts connect over 127.0.0.1 only")
        self.conn = mavutil.mavlink_connection(url, source_system=source_system,
                                               source_component=d.MAV_COMP_ID_MISSIONPLANNER)
        self.conn.mav = d.MAVLink(self.conn, srcSystem=source_system, srcComponent=d.MAV_COMP_ID_MISSIONPLANNER)
        self.conn.mav.robust_parsing = True
        self.conn.first_byte = False  # no protocol auto-switch: it would replace the project dialect
        self.conn.WIRE_PROTOCOL_VERSION = "2.0"
        self.target_system, self.target_component = target_system, target_component
        self.wall_timeout_s = float(wall_timeout_s)
        self.heartbeat_period_s = float(heartbeat_period_s)
        self.send_heartbeats = True
        self.alive = lambda: True
        """Set by a harness to a callable that is False once the simulation has ended: waits then fail at once."""
        self.last: dict[str, object] = {}
        self.statustexts: list[str] = []
        self.sim_time_s = 0.0
        self._last_hb_wall = -math.inf
        self._last_hb_sim = -math.inf

    # ------------------------------------------------------------------ plumbing
    def close(self) -> None:
        self.conn.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _heartbeat(self) -> None:
        """HEARTBEAT every ``heartbeat_period_s`` of wall time *and* of simulated time: the vehicle's GCS
        failsafe counts simulated seconds, which pass faster than wall seconds in lockstep."""
        now = time.monotonic()
        due = now - self._last_hb_wall >= self.heartbeat_period_s or \
            self.sim_time_s - self._last_hb_sim >= self.heartbeat_period_s
        if self.send_heartbeats and due and self._has_peer():
            self.conn.mav.heartbeat_send(d.MAV_TYPE_GCS, d.MAV_AUTOPILOT_INVALID, 0, 0, d.MAV_STATE_ACTIVE)
            self._last_hb_wall, self._last_hb_sim = now, self.sim_time_s

    def _has_peer(self) -> bool:
        return not getattr(self.conn, "udp_server", False) or bool(self.peers())

    def peers(self) -> list:
        """Addresses the vehicle has talked to us from (pymavlink: ``clients``, older ``last_address``)."""
        clients = getattr(self.conn, "clients", None)
        if clients:
            return sorted(clients)
        last = getattr(self.conn, "last_address", None)
        return [last] if last else []

    def pump(self, timeout_s: float = 0.1):
        """Receive one message (or None within ``timeout_s`` wall seconds); keep state; send heartbeats."""
        self._heartbeat()
        msg = self.conn.recv_match(blocking=True, timeout=timeout_s)
        if msg is None or msg.get_type() == "BAD_DATA":
            return None
        if msg.get_srcSystem() != self.target_system:
            return msg
        kind = msg.get_type()
        self.last[kind] = msg
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None and kind in ("ATTITUDE", "GLOBAL_POSITION_INT", "SYSTEM_TIME"):
            self.sim_time_s = boot_ms / 1000.0
        if kind == "STATUSTEXT":
            self.statustexts.append(msg.text)
        return msg

    def wait(self, what: str, predicate, timeout_s: float, minimum_duration_s: float = 0.0):
        """Pump messages until ``predicate(self)`` holds for ``minimum_duration_s`` of simulated time;
        :class:`WaitTimeout` after ``timeout_s`` simulated (or ``wall_timeout_s`` wall) seconds."""
        t0_sim, t0_wall = self.sim_time_s, time.monotonic()
        held_since = None
        while True:
            self.pump(0.05)
            ok = bool(predicate(self))
            if ok:
                held_since = self.sim_time_s if held_since is None else held_since
                if self.sim_time_s - held_since >= minimum_duration_s:
                    return True
            else:
                held_since = None
            ended = not self.alive()
            if ended or self.sim_time_s - t0_sim > timeout_s or time.monotonic() - t0_wall > self.wall_timeout_s:
                raise WaitTimeout(("simulation ended: " if ended else "") +f"{what}: not seen within {timeout_s:g} s simulated "
                                  f"({time.monotonic() - t0_wall:.1f} s wall); last: {self._describe()}")

    def _describe(self) -> str:
        parts = []
        hb, pos, hud = self.last.get("HEARTBEAT"), self.last.get("GLOBAL_POSITION_INT"), self.last.get("VFR_HUD")
        if hb is not None:
            parts.append(f"mode {MODE_NAMES.get(hb.custom_mode, hb.custom_mode)}")
        if pos is not None:
            parts.append(f"alt {pos.alt / 1e3:.1f} m, hdg {pos.hdg / 100:.1f} deg")
        if hud is not None:
            parts.append(f"airspeed {hud.airspeed:.2f} m/s")
        parts.append(f"t {self.sim_time_s:.1f} s")
        return ", ".join(parts)

    # ------------------------------------------------------------------ waits
    def wait_heartbeat(self, timeout_s: float = 60.0) -> None:
        """The vehicle's first HEARTBEAT (wall-clock timeout: before it there is no simulated time)."""
        t0 = time.monotonic()
        while "HEARTBEAT" not in self.last:
            self.pump(0.1)
            if time.monotonic() - t0 > timeout_s:
                raise WaitTimeout(f"no HEARTBEAT from system {self.target_system} within {timeout_s:g} s")
        self.conn.target_system, self.conn.target_component = self.target_system, self.target_component

    def wait_ready(self, timeout_s: float = 120.0) -> None:
        """Armed and its estimate trustworthy (HEARTBEAT armed and state ACTIVE)."""
        self.wait("vehicle armed and active", lambda g: (h := g.last.get("HEARTBEAT")) is not None
                  and h.base_mode & d.MAV_MODE_FLAG_SAFETY_ARMED and h.system_status == d.MAV_STATE_ACTIVE, timeout_s)

    def wait_mode(self, name: str, timeout_s: float = 10.0) -> None:
        want = MODES[name]
        self.wait(f"mode {name}", lambda g: (h := g.last.get("HEARTBEAT")) is not None and h.custom_mode == want,
                  timeout_s)

    def altitude_m(self) -> float:
        pos = self.last.get("GLOBAL_POSITION_INT")
        return math.nan if pos is None else pos.alt / 1e3

    def heading_deg(self) -> float:
        pos = self.last.get("GLOBAL_POSITION_INT")
        return math.nan if pos is None else pos.hdg / 100.0

    def wait_altitude(self, alt_min_m: float, alt_max_m: float, timeout_s: float = 300.0,
                      minimum_duration_s: float = 0.0) -> None:
        """Altitude above MSL (GLOBAL_POSITION_INT.alt) within [alt_min_m, alt_max_m]."""
        self.wait(f"altitude in {alt_min_m:g}..{alt_max_m:g} m", lambda g: alt_min_m <= g.altitude_m() <= alt_max_m,
                  timeout_s, minimum_duration_s)

    def wait_heading(self, heading_deg: float, accuracy_deg: float = 5.0, timeout_s: float = 300.0,
                     minimum_duration_s: float = 0.0) -> None:
        self.wait(f"heading {heading_deg:g} +- {accuracy_deg:g} deg",
                  lambda g: abs((g.heading_deg() - heading_deg + 180.0) % 360.0 - 180.0) <= accuracy_deg,
                  timeout_s, minimum_duration_s)

    def wait_waypoint(self, seq_start: int, seq_end: int, timeout_s: float = 600.0) -> None:
        """MISSION_CURRENT passes ``seq_start`` and reaches ``seq_end`` (or MISSION_ITEM_REACHED of it)."""
        seen = {"start": False}

        def pred(g):
            cur = g.last.get("MISSION_CURRENT")
            reached = g.last.get("MISSION_ITEM_REACHED")
            if cur is not None and cur.seq >= seq_start:
                seen["start"] = True
            return seen["start"] and ((cur is not None and cur.seq >= seq_end)
                                      or (reached is not None and reached.seq >= seq_end))

        self.wait(f"waypoint {seq_start}..{seq_end}", pred, timeout_s)

    def wait_statustext(self, text: str, timeout_s: float = 30.0) -> str:
        start = len(self.statustexts)
        self.wait(f"STATUSTEXT containing {text!r}", lambda g: any(text in s for s in g.statustexts[start:]), timeout_s)
        return next(s for s in self.statustexts[start:] if text in s)

    def wait_message(self, kind: str, timeout_s: float = 10.0, condition=None):
        """The next ``kind`` message (optionally one for which ``condition(msg)`` holds)."""
        box = {}

        def pred(g):
            m = g.last.get(kind)
            if m is not None and m is not box.get("old") and (condition is None or condition(m)):
                box["msg"] = m
                return True
            return False

        box["old"] = self.last.get(kind)
        self.wait(f"message {kind}", pred, timeout_s)
        return box["msg"]

    # ------------------------------------------------------------------ commands
    def run_cmd(self, command: int, p1=0.0, p2=0.0, p3=0.0, p4=0.0, p5=0.0, p6=0.0, p7=0.0, *,
                want_result: int = d.MAV_RESULT_ACCEPTED, timeout_s: float = 10.0) -> int:
        """COMMAND_LONG and wait for its COMMAND_ACK; :class:`CommandRefused` on another result."""
        self.last.pop("COMMAND_ACK", None)
        self.conn.mav.command_long_send(self.target_system, self.target_component, command, 0,
                                        p1, p2, p3, p4, p5, p6, p7)
        return self._ack(command, want_result, timeout_s)

    def run_cmd_int(self, command: int, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0, *,
                    frame: int = d.MAV_FRAME_GLOBAL, want_result: int = d.MAV_RESULT_ACCEPTED,
                    timeout_s: float = 10.0) -> int:
        self.last.pop("COMMAND_ACK", None)
        self.conn.mav.command_int_send(self.target_system, self.target_component, frame, command, 0, 0,
                                       p1, p2, p3, p4, int(x), int(y), z)
        return self._ack(command, want_result, timeout_s)

    def _ack(self, command: int, want_result: int, timeout_s: float) -> int:
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            msg = self.pump(0.05)
            if msg is not None and msg.get_type() == "COMMAND_ACK" and msg.command == command:
                if msg.result != want_result:
                    raise CommandRefused(f"command {command}: {RESULT_NAMES.get(msg.result, msg.result)} "
                                         f"(wanted {RESULT_NAMES.get(want_result, want_result)}); "
                                         f"last STATUSTEXT: {self.statustexts[-1:] or '-'}")
                return msg.result
        raise WaitTimeout(f"no COMMAND_ACK for command {command} within {timeout_s:g} s wall")

    def change_mode(self, name: str, timeout_s: float = 10.0) -> None:
        self.run_cmd(d.MAV_CMD_DO_SET_MODE, d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODES[name])
        self.wait_mode(name, timeout_s)

    def change_altitude(self, alt_m: float, relative: bool = False) -> None:
        """Hold ``alt_m`` (m above MSL, or above home when ``relative``)."""
        self.run_cmd(d.MAV_CMD_DO_CHANGE_ALTITUDE, alt_m,
                     d.MAV_FRAME_GLOBAL_RELATIVE_ALT if relative else d.MAV_FRAME_GLOBAL)

    def change_heading(self, heading_deg: float) -> None:
        self.run_cmd(d.MAV_CMD_GUIDED_CHANGE_HEADING, 1, heading_deg % 360.0)

    def change_speed(self, airspeed_m_s: float) -> None:
        self.run_cmd(d.MAV_CMD_DO_CHANGE_SPEED, 0, airspeed_m_s, -1)

    def reposition(self, lat_deg: float, lon_deg: float, alt_m: float, radius_m: float = 0.0) -> None:
        self.run_cmd_int(d.MAV_CMD_DO_REPOSITION, -1, d.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, radius_m, math.nan,
                         int(round(lat_deg * 1e7)), int(round(lon_deg * 1e7)), alt_m)

    def manual_control(self, pitch: float = 0.0, roll: float = 0.0, throttle: float = 0.0, yaw: float = 0.0) -> None:
        """MANUAL_CONTROL sticks, each -1..1 (pitch forward = nose down, throttle 0 = centre); the vehicle
        holds them until the next one."""
        self.conn.mav.manual_control_send(self.target_system, int(round(pitch * 1000)), int(round(roll * 1000)),
                                          int(round(500 + throttle * 500)), int(round(yaw * 1000)), 0)

    def pitch_step(self, pitch_deg: float, side: str = "both", wait: bool = True) -> None:
        """Paper scenario S1: both pitch commands ``pitch_deg`` above trim, in FBWA (attitude mode) with the
        pitch stick; PITCH_LIM is raised first if it is below the step. ``wait`` False: the mode change's
        acknowledgement only, not its heartbeat (the stick follows at once; a lockstep hold)."""
        if side != "both":
            raise ValueError("only a pitch step on both sides can be commanded (FBWA's pitch stick)")
        lim = self.get_parameter("PITCH_LIM")
        if lim < abs(pitch_deg):
            lim = abs(pitch_deg)
            if abs(self.set_parameter("PITCH_LIM", lim) - lim) > 1e-4:
                raise CommandRefused(f"PITCH_LIM {lim} refused; last STATUSTEXT: {self.statustexts[-1:] or '-'}")
        if wait:
            self.change_mode("FBWA")
        else:
            self.run_cmd(d.MAV_CMD_DO_SET_MODE, d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODES["FBWA"])
        self.manual_control(pitch=-pitch_deg / lim)

    # ------------------------------------------------------------------ parameters
    def get_parameter(self, name: str, timeout_s: float = 10.0) -> float:
        self.conn.mav.param_request_read_send(self.target_system, self.target_component, name.encode(), -1)
        msg = self.wait_message("PARAM_VALUE", timeout_s, lambda m: _pname(m) == name)
        return float(msg.param_value)

    def set_parameter(self, name: str, value: float, timeout_s: float = 10.0) -> float:
        """PARAM_SET; returns the value the vehicle answers (the old one when it refused)."""
        self.conn.mav.param_set_send(self.target_system, self.target_component, name.encode(), float(value),
                                     d.MAV_PARAM_TYPE_REAL32)
        msg = self.wait_message("PARAM_VALUE", timeout_s, lambda m: _pname(m) == name)
        return float(msg.param_value)

    def fetch_parameters(self, timeout_s: float = 30.0) -> dict[str, float]:
        """The whole parameter list (PARAM_REQUEST_LIST)."""
        out: dict[str, float] = {}
        count = {"n": None}
        self.conn.mav.param_request_list_send(self.target_system, self.target_component)
        t0 = time.monotonic()
        while count["n"] is None or len(out) < count["n"]:
            msg = self.pump(0.05)
            if msg is not None and msg.get_type() == "PARAM_VALUE":
                out[_pname(msg)] = float(msg.param_value)
                count["n"] = msg.param_count
            if time.monotonic() - t0 > timeout_s:
                raise WaitTimeout(f"parameter list: {len(out)} of {count['n']} within {timeout_s:g} s")
        return out

    # ------------------------------------------------------------------ missions
    def upload_mission(self, items, timeout_s: float = 30.0) -> None:
        """Upload ``items`` (autopilot.mission.MissionItem, seq 0..n-1) with the INT protocol."""
        self.conn.mav.mission_count_send(self.target_system, self.target_component, len(items),
                                         d.MAV_MISSION_TYPE_MISSION)
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            msg = self.pump(0.05)
            if msg is None:
                continue
            kind = msg.get_type()
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                it = items[msg.seq]
                self.conn.mav.mission_item_int_send(self.target_system, self.target_component, it.seq, it.frame,
                                                    it.command, it.current, it.autocontinue, it.param1, it.param2,
                                                    it.param3, it.param4, it.x, it.y, it.z,
                                                    d.MAV_MISSION_TYPE_MISSION)
            elif kind == "MISSION_ACK":
                if msg.type != d.MAV_MISSION_ACCEPTED:
                    raise CommandRefused(f"mission upload refused: result {msg.type}; "
                                         f"last STATUSTEXT: {self.statustexts[-1:] or '-'}")
                return
        raise WaitTimeout(f"mission upload not acknowledged within {timeout_s:g} s")

    def download_mission(self, timeout_s: float = 30.0) -> list:
        """The vehicle's mission as MISSION_ITEM_INT messages, in order."""
        self.conn.mav.mission_request_list_send(self.target_system, self.target_component, d.MAV_MISSION_TYPE_MISSION)
        count = self.wait_message("MISSION_COUNT", 10.0).count
        items = []
        for seq in range(count):
            self.conn.mav.mission_request_int_send(self.target_system, self.target_component, seq,
                                                   d.MAV_MISSION_TYPE_MISSION)
            items.append(self.wait_message("MISSION_ITEM_INT", timeout_s, lambda m, s=seq: m.seq == s))
        self.conn.mav.mission_ack_send(self.target_system, self.target_component, d.MAV_MISSION_ACCEPTED,
                                       d.MAV_MISSION_TYPE_MISSION)
        return items


def _pname(msg) -> str:
    pid = msg.param_id
    return (pid.decode(errors="replace") if isinstance(pid, bytes) else pid).rstrip("\x00")
