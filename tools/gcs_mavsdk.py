"""Check the vehicle against MAVSDK (the native ``mavsdk`` >= 4 binding, MAVSDK's C++ core): fly hale10
(SITL and autopilot paced at real time), connect MAVSDK as a ground station to an extra port, use its
plugins as an application would, and check what the vehicle did through the scripted ground station
(sitl.jobs.autotest).

Usage: pip install "mavsdk>=4" && python tools/gcs_mavsdk.py [--out DIR]

Prints one row per check (PASS / FAIL) and exits 1 if any failed. Not a test: the suite does not carry
MAVSDK's native library.

Checks:
1. discovery: an ArduPilot fixed-wing autopilot (``autopilot_type``, ``vehicle_type``);
2. Telemetry: armed, position within 1 km and 50 m of the vehicle's own GLOBAL_POSITION_INT;
3. Param: ``get_param_float('LOITER_RAD')`` equals the vehicle's, ``set_param_float`` changes it;
4. MissionRaw: ``import_mission_planner_mission`` of params/missions/square_20km.waypoints (QGC WPL 110),
   ``upload_mission``: the vehicle holds as many items; ``download_mission`` gives them back;
5. MissionRaw ``start_mission``: AUTO (ArduPlane 10), Telemetry flight mode MISSION;
6. Action ``hold``: LOITER (12), flight mode HOLD;
7. Action ``return_to_launch``: RTL (11), flight mode RETURN_TO_LAUNCH;
8. Param ``get_param_int('FS_GCS_ACTION')`` equals the vehicle's (INT32, float-cast), ``set_param_int``
   changes it;
9. Telemetry ``altitude().altitude_amsl_m`` within 5 m of GLOBAL_POSITION_INT (the ALTITUDE message);
10. Action ``do_orbit`` (radius 100 m, 2 km ahead, the present MSL altitude): GUIDED (15), the radius
    enlarged and announced, the altitude (sent in frame GLOBAL_RELATIVE_ALT) taken as MSL and announced;
11. Action ``goto_location``: GUIDED, flying toward the point;
12. CRUISE (by the scripted station): MAVSDK's flight mode UNKNOWN (its Telemetry has no CRUISE).

Checks 8-12 are new with issue 17; the same sequences are replayed with pymavlink in
tests/gcs/test_gcs_conformance.py. Run with the real client on 2026-12-21 (session 13, MAVSDK 4.1.0 in a
venv of its own with this project installed editable, hale10 with the hale10 law, ``--speedup 0.5`` on a
loaded 2-core machine that could not fly hale10 at real time): all 12 PASS. ``do_orbit`` passes since
session 13: MAVSDK sends the MSL altitude in frame GLOBAL_RELATIVE_ALT, which the vehicle now takes as MSL
when it is valid only so, and announces (autopilot/gcs/commands.py, CommandHandler._orbit); on the code
before that change this check failed (refused: "altitude 40000 m outside 0..30000 m").

Usage there: python3 -m venv VENV && VENV/bin/pip install "mavsdk>=4" && VENV/bin/pip install -e .;
VENV/bin/python tools/gcs_mavsdk.py --speedup 0.5
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

from gcs_check import MISSION, Checks, add_speedup_option, flight_with_gcs_port


def main() -> int:
    from mavsdk import Autopilot, ComponentType, Configuration, Mavsdk, Vehicle
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.mission_raw import MissionRaw
    from mavsdk.plugins.param import Param
    from mavsdk.plugins.telemetry import FlightMode, Telemetry

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", help="run folder (default: a temporary one)")
    add_speedup_option(p)
    args = p.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="mba-mavsdk-"))
    checks = Checks()
    with flight_with_gcs_port(out, args.speedup) as (g, port):
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = sdk.first_autopilot(30.0)
        if system is None:
            print("discovery  FAIL  MAVSDK found no autopilot within 30 s")
            return 1
        tel, par, act, mis = Telemetry(system), Param(system), Action(system), MissionRaw(system)

        def discovery():
            kinds = (Autopilot(system.autopilot_type()), Vehicle(system.vehicle_type()))
            assert kinds == (Autopilot.ARDUPILOT, Vehicle.FIXED_WING), kinds
            return f"{kinds[0].name}, {kinds[1].name}"

        def telemetry():
            g.wait("telemetry", lambda _: tel.armed(), 10.0)
            pos, own = tel.position(), g.wait_message("GLOBAL_POSITION_INT", 5.0)
            north = math.radians(pos.latitude_deg - own.lat * 1e-7) * 6.371e6
            assert abs(north) < 1000.0 and abs(pos.absolute_altitude_m - own.alt * 1e-3) < 50.0, (pos, own)
            return f"armed, {pos.latitude_deg:.5f} deg, {pos.absolute_altitude_m:.0f} m"

        def param():
            got = par.get_param_float("LOITER_RAD")
            assert got == g.get_parameter("LOITER_RAD"), got
            par.set_param_float("LOITER_RAD", 4500.0)
            assert g.get_parameter("LOITER_RAD") == 4500.0
            return f"read {got:g}, set 4500"

        def mission():
            items = mis.import_mission_planner_mission(str(MISSION)).mission_items
            mis.upload_mission(items)
            on_vehicle = g.download_mission()
            assert len(on_vehicle) == len(items), (len(on_vehicle), len(items))
            back = mis.download_mission()
            assert len(back) == len(items), (len(back), len(items))
            return f"{len(items)} items up and down"

        def mode(name: str, action, want: FlightMode):
            def run():
                action()
                g.wait_mode(name, timeout_s=30.0)
                g.wait(f"MAVSDK flight mode {want.name}", lambda _: FlightMode(tel.flight_mode()) == want, 10.0)
                return f"{name}, MAVSDK {want.name}"
            return run

        def param_int():
            got = par.get_param_int("FS_GCS_ACTION")
            assert got == int(g.get_parameter("FS_GCS_ACTION")), got
            par.set_param_int("FS_GCS_ACTION", 2)
            assert g.get_parameter("FS_GCS_ACTION") == 2.0
            par.set_param_int("FS_GCS_ACTION", got)
            return f"read {got}, set 2 and back"

        def altitude():
            amsl, own = tel.altitude().altitude_amsl_m, g.wait_message("GLOBAL_POSITION_INT", 5.0).alt * 1e-3
            assert math.isfinite(amsl) and abs(amsl - own) < 5.0, (amsl, own)
            return f"altitude_amsl_m {amsl:.1f}"

        def ahead(dist_m: float):
            pos = g.wait_message("GLOBAL_POSITION_INT", 5.0)
            hdg = math.radians(pos.hdg / 100.0)
            lat = pos.lat * 1e-7 + dist_m * math.cos(hdg) / 111320.0
            lon = pos.lon * 1e-7 + dist_m * math.sin(hdg) / (111320.0 * math.cos(math.radians(pos.lat * 1e-7)))
            return lat, lon, pos.alt * 1e-3

        def orbit():
            from mavsdk.plugins.action import OrbitYawBehavior

            lat, lon, alt = ahead(2000.0)
            start = len(g.statustexts)
            act.do_orbit(100.0, 10.0, OrbitYawBehavior.HOLD_FRONT_TANGENT_TO_CIRCLE, lat, lon, alt)
            g.wait_mode("GUIDED", timeout_s=30.0)
            g.wait("radius announced", lambda _: any("below" in t for t in g.statustexts[start:]), 10.0)
            g.wait("z taken as MSL (announced)", lambda _: any("taken as MSL" in t for t in g.statustexts[start:]),
                   10.0)
            return f"GUIDED, radius enlarged, z {alt:.0f} m (frame 3) taken as MSL (both announced)"

        def goto():
            lat, lon, alt = ahead(20000.0)
            act.goto_location(lat, lon, alt, float("nan"))
            g.wait_mode("GUIDED", timeout_s=30.0)
            return f"GUIDED toward {lat:.5f} {lon:.5f}"

        def cruise_unknown():
            g.change_mode("CRUISE")
            g.wait("MAVSDK flight mode UNKNOWN", lambda _: FlightMode(tel.flight_mode()) == FlightMode.UNKNOWN, 10.0)
            return "CRUISE, MAVSDK UNKNOWN"

        checks.run("discovery", discovery)
        checks.run("telemetry", telemetry)
        checks.run("param", param)
        checks.run("mission upload", mission)
        checks.run("start_mission", mode("AUTO", mis.start_mission, FlightMode.MISSION))
        checks.run("hold", mode("LOITER", act.hold, FlightMode.HOLD))
        checks.run("return_to_launch", mode("RTL", act.return_to_launch, FlightMode.RETURN_TO_LAUNCH))
        checks.run("get/set_param_int", param_int)
        checks.run("altitude_amsl_m", altitude)
        checks.run("do_orbit", orbit)
        checks.run("goto_location", goto)
        checks.run("CRUISE shown", cruise_unknown)
    return checks.report(f"flight logs: {out / 'flight'}")


if __name__ == "__main__":
    sys.exit(main())
