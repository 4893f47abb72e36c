"""``mba bench robustness``: a lockstep flight (``mba sitl`` and ``mba autopilot`` as processes, a per-run
link key, one ground-station endpoint) flown twice with the same seed: undisturbed, then while this
process sends ``total`` datagrams (default 1,000,000) to its four ports in turn, paced at ``rate`` per
second:

- the autopilot's SITL link port: MBA_FRAME far ahead (frame_no 0xFFFFFFF0 - k, time_usec 1e12), with
  and without the real token (it has leaked: only the address check stops it), and garbage;
- the SITL's port: MBA_ACTUATOR_COMMANDS over a window of frame numbers, with and without the token;
- the control port: MBA_SIM_EVENT gyro biases (NaN and 0.5 rad/s) without the token;
- the ground-station port: valid packets the services refuse (PARAM_REQUEST_READ of no parameter,
  COMMAND_LONG of no command), valid packets no service handles (ATTITUDE), CRC-corrupted and random
  garbage.

Printed: the datagrams sent per port, every counter that caught them (autopilot link, SITL link,
control channel, ground-station endpoint; the difference is what the kernel dropped because the
socket's queue was full: a receiver reads its socket at its own pace), and the flight's deviation from the undisturbed one (largest
attitude and position difference of any aircraft; in lockstep both must be 0: bit-identical).
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

HOST = "127.0.0.1"


def _ports(k: int) -> list[int]:
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(k)]
    try:
        for s in socks:
            s.bind((HOST, 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def _payloads(token: int) -> dict[str, list[bytes]]:
    from autopilot.interface.mavlink import dialect as d
    from sitl.models.sensors import SENSORS

    sitl_mav = d.MAVLink(None, srcSystem=1, srcComponent=158)
    ap_mav = d.MAVLink(None, srcSystem=1, srcComponent=1)
    tool = d.MAVLink(None, srcSystem=1, srcComponent=190)
    gcs = d.MAVLink(None, srcSystem=250, srcComponent=190)
    rnd = np.random.default_rng(16)
    garbage = [bytes(rnd.integers(0, 256, int(n), dtype=np.uint8)) for n in rnd.integers(1, 300, 16)]
    gyro = SENSORS.index("gyro")
    bad_crc = bytearray(d.MAVLink_command_long_message(1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0).pack(gcs))
    bad_crc[-1] ^= 0xFF
    return {
        "autopilot link": [d.MAVLink_mba_frame_message(0xFFFFFFF0 - k, 10**12, 0, 0, t).pack(sitl_mav)
                           for k in range(64) for t in (0, token)] + garbage,
        "sitl link": [d.MAVLink_mba_actuator_commands_message(f, 0, [0.5] * 50, 15, t).pack(ap_mav)
                      for f in range(0, 6000, 50) for t in (0, token)] + garbage,
        "control": [d.MAVLink_mba_sim_event_message(0, 5, k, gyro, b, t).pack(tool)
                    for k in range(3) for b in ([float("nan")] * 4, [0.5, 0, 0, 0]) for t in (0, token ^ 1)],
        "ground station": [d.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1).pack(gcs),
                           d.MAVLink_command_long_message(1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0).pack(gcs),
                           d.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(gcs),
                           bytes(bad_crc)] + garbage,
    }


def _attack(ports: dict, token: int, total: int, rate: float, running, sent: dict) -> None:
    """Send ``total`` datagrams round-robin over the ports, ``rate`` per second, while ``running()``."""
    payloads = _payloads(token)
    plan = [(name, (HOST, ports[name]), payloads[name]) for name in payloads]
    per_ms = max(1, int(round(rate / 1000.0)))
    n = 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((HOST, 0))
        tick = time.monotonic()
        while n < total and running():
            for _ in range(min(per_ms, total - n)):
                name, addr, data = plan[n % len(plan)]
                try:
                    s.sendto(data[(n // len(plan)) % len(data)], addr)
                    sent[name] += 1
                except OSError:
                    pass
                n += 1
            tick += 0.001
            lag = tick - time.monotonic()
            if lag > 0:
                time.sleep(lag)


def fly(run_dir: Path, airframe: str, duration_s: float, seed: int, total: int = 0, rate: float = 50_000.0) -> dict:
    """One lockstep flight, attacked with ``total`` datagrams (0: undisturbed); its counters and truth."""
    from autopilot.interface.link_key import write_link_key

    run_dir.mkdir(parents=True, exist_ok=True)
    p_sitl, p_ap, p_ctl, p_gcs = _ports(4)
    key = run_dir / "link.key"
    token = write_link_key(key)
    parm = run_dir / "ap.parm"
    parm.write_text("EKF_SETTLE_S 1\n")
    log = run_dir / "truth.npz"
    py = [sys.executable, "-m", "sitl"]
    sitl = subprocess.Popen(py + ["sitl", "--airframe", airframe, "--lockstep", "--bind", f"{HOST}:{p_sitl}",
                                  "--autopilot", f"{HOST}:{p_ap}", "--control-port", str(p_ctl), "--duration",
                                  f"{duration_s:g}", "--seed", str(seed), "--timeout", "60", "--log", str(log),
                                  "--link-key", str(key)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    ap = subprocess.Popen(py + ["autopilot", "--airframe", airframe, "--bind", f"{HOST}:{p_ap}", "--sitl",
                                f"{HOST}:{p_sitl}", "--gcs", f"udpin:{HOST}:{p_gcs}", "--timeout", "5", "--json",
                                "--params", str(parm), "--link-key", str(key)],
                          stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    sent = {"autopilot link": 0, "sitl link": 0, "control": 0, "ground station": 0}
    err_lines: list[str] = []
    started = threading.Event()

    def read_err():
        for line in sitl.stderr:
            err_lines.append(line)
            if "control port" in line:
                started.set()

    reader = threading.Thread(target=read_err, daemon=True)
    reader.start()
    t0 = time.monotonic()
    try:
        if total:
            if not started.wait(120.0):
                raise RuntimeError("mba sitl did not start")
            time.sleep(2.0)  # the autopilot's first loop compiles; then every port is read
            _attack({"autopilot link": p_ap, "sitl link": p_sitl, "control": p_ctl, "ground station": p_gcs},
                    token, total, rate, lambda: sitl.poll() is None, sent)
        sitl.wait(timeout=3600)
        out, _ = ap.communicate(timeout=120)
    finally:
        for p in (sitl, ap):
            if p.poll() is None:
                p.kill()
                p.wait(10)
        reader.join(5.0)
    last = [ln for ln in err_lines if "; link {" in ln]
    if sitl.returncode != 0 or not last:
        raise RuntimeError("mba sitl failed:\n" + "".join(err_lines[-5:]))
    ap_json = json.loads(out.strip().splitlines()[-1])
    with np.load(log) as data:
        truth = {k: data[k] for k in data.files}
    return {"sent": sent, "wall_s": time.monotonic() - t0, "truth": truth, "autopilot": ap_json,
            "sitl": json.loads(last[-1].split("; link ", 1)[1].split("; control ", 1)[0]),
            "control": json.loads(last[-1].split("; control ", 1)[1])}


def bench_robustness(airframe: str = "demo3", duration_s: float = 30.0, total: int = 1_000_000,
                     rate: float = 50_000.0, seed: int = 3) -> list[dict]:
    """Rows: per port, what was sent and what caught it; then the deviation."""
    with tempfile.TemporaryDirectory(prefix="mba-robust-") as tmp:
        clean = fly(Path(tmp) / "clean", airframe, duration_s, seed)
        hit = fly(Path(tmp) / "attacked", airframe, duration_s, seed, total, rate)
    a, b = clean["truth"], hit["truth"]
    same = a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    ap_link, sitl_link = hit["autopilot"]["link"], hit["sitl"]
    gcs = hit["autopilot"].get("gcs", {}).get("endpoints", [{}])[0]
    sent = hit["sent"]
    total_sent = sum(sent.values())
    rows = [
        {"port": "autopilot link", "sent": sent["autopilot link"],
         "caught": f"foreign {ap_link['foreign']}, forged {ap_link['forged']}, out_of_window "
                   f"{ap_link['out_of_window']}, bad {ap_link['bad']}",
         "moved": f"lost {ap_link['lost']}, duplicates {ap_link['duplicates']}, frames {ap_link['frames']}"},
        {"port": "sitl link", "sent": sent["sitl link"],
         "caught": f"foreign {sitl_link['foreign']}, forged {sitl_link['forged']}, out_of_window "
                   f"{sitl_link['out_of_window']}, bad {sitl_link['bad']}",
         "moved": f"duplicates {sitl_link['duplicates']}, commands {sitl_link['commands']}"},
        {"port": "control", "sent": sent["control"],
         "caught": f"forged {hit['control']['forged']}, rejected {hit['control']['rejected']}", "moved": "-"},
        {"port": "ground station", "sent": sent["ground station"],
         "caught": f"read {gcs.get('datagrams_in')}, bad {gcs.get('bad')}, unwanted {gcs.get('unwanted')}, "
                   f"capped {gcs.get('capped')}, budget_stops {gcs.get('budget_stops')}",
         "moved": f"handled {hit['autopilot'].get('gcs', {}).get('handled')}"},
        {"port": "flight", "sent": total_sent,
         "caught": f"{duration_s:g} s simulated; attacked run {hit['wall_s']:.0f} s wall, clean {clean['wall_s']:.0f} s",
         "moved": "bit-identical" if same else
                  f"attitude {np.degrees(np.abs(a['euler_rad'] - b['euler_rad']).max()):.3g} deg, position "
                  f"{np.abs(a['position_ned_m'] - b['position_ned_m']).max():.3g} m"},
    ]
    return rows

