"""A short lockstep flight of ``mba sitl`` and ``mba autopilot`` (no ground station) as two processes on
127.0.0.1, optionally through a :class:`Relay` that drops, duplicates and reorders datagrams, and with an
``attack`` run in a thread while they fly. Both processes are stopped by their PIDs, bounded in time.
"""

from __future__ import annotations

import json
import select
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from autopilot.interface.link_key import write_link_key

from processes import free_ports, stop

HOST = "127.0.0.1"


class Relay:
    """UDP relay between the SITL and the autopilot, in a thread, deterministic in its pattern.

    Per direction ("down" SITL -> autopilot, "up" autopilot -> SITL) the datagrams are numbered 1, 2, ...;
    every ``drop``-th is dropped, every ``dup``-th sent twice, every ``hold``-th held back and sent after
    the next datagram of its direction (reordered; at the latest after ``max_hold_s``). ``sitl_side`` is
    the address the SITL sends to, ``autopilot_side`` the one the autopilot sends to.
    """

    def __init__(self, sitl_addr, autopilot_addr, drop: int = 7, dup: int = 5, hold: int = 11,
                 max_hold_s: float = 0.5):
        self.socks = {d: socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for d in ("down", "up")}
        for s in self.socks.values():
            s.bind((HOST, 0))
        # "down" arrives on the socket the SITL sends to and leaves from the one the autopilot talks to
        self.route = {self.socks["down"]: ("down", self.socks["up"], tuple(autopilot_addr)),
                      self.socks["up"]: ("up", self.socks["down"], tuple(sitl_addr))}
        self.sitl_side = self.socks["down"].getsockname()
        self.autopilot_side = self.socks["up"].getsockname()
        self.drop, self.dup, self.hold, self.max_hold_s = drop, dup, hold, max_hold_s
        self.count = {"down": 0, "up": 0}
        self.dropped = {"down": 0, "up": 0}
        self.duplicated = {"down": 0, "up": 0}
        self.reordered = {"down": 0, "up": 0}
        self._held: dict[str, tuple[float, bytes] | None] = {"down": None, "up": None}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> "Relay":
        self._thread.start()
        return self

    def _flush(self, direction: str, now: float, force: bool) -> None:
        held = self._held[direction]
        if held is not None and (force or now - held[0] > self.max_hold_s):
            _, out, dest = next(v for v in self.route.values() if v[0] == direction)
            out.sendto(held[1], dest)
            self._held[direction] = None
            self.reordered[direction] += force

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select(list(self.route), [], [], 0.01)
            now = time.monotonic()
            for sock in ready:
                try:
                    data = sock.recv(65535)
                except OSError:
                    continue
                direction, out, dest = self.route[sock]
                self.count[direction] += 1
                n = self.count[direction]
                if n % self.drop == 0:
                    self.dropped[direction] += 1
                    continue
                if n % self.hold == 0 and self._held[direction] is None:
                    self._held[direction] = (now, data)
                    continue
                self.duplicated[direction] += n % self.dup == 0
                for _ in range(2 if n % self.dup == 0 else 1):
                    try:
                        out.sendto(data, dest)
                    except OSError:
                        pass
                self._flush(direction, now, force=True)
            for d in ("down", "up"):
                self._flush(d, now, force=False)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        for s in self.socks.values():
            s.close()


def _read_lines(stream, lines: list, seen: threading.Event, marker: str) -> None:
    for line in stream:
        lines.append(line)
        if marker in line:
            seen.set()


def fly_pair(tmp: Path, duration_s: float = 4.0, seed: int = 5, key: bool = True, relay: dict | None = None,
             attack=None, resend_s: float | None = None, airframe: str = "demo3", name: str = "run",
             params: dict | None = None) -> dict:
    """Fly; returns {"truth": arrays, "sitl": final link counters, "control": control counters,
    "autopilot": the autopilot's JSON, "relay": the relay or None, "attack": what ``attack`` returned}.

    ``params``: autopilot parameters (default EKF_SETTLE_S 1 s: the laws engage at about 1 s, so a short
    flight flies them). ``attack(ports, token)`` runs in a thread once both processes have bound their sockets; ``ports`` has
    ``sitl``, ``autopilot`` and ``control``. ``relay``: keyword arguments of :class:`Relay`.
    """
    tmp = Path(tmp)
    p_sitl, p_ap, p_ctl = free_ports(3)
    token = write_link_key(tmp / f"{name}.key") if key else 0
    keyarg = ["--link-key", str(tmp / f"{name}.key")] if key else []
    relay_obj = Relay((HOST, p_sitl), (HOST, p_ap), **relay) if relay is not None else None
    sitl_peer = relay_obj.sitl_side if relay_obj else (HOST, p_ap)
    ap_peer = relay_obj.autopilot_side if relay_obj else (HOST, p_sitl)
    log = tmp / f"{name}.npz"
    py = [sys.executable, "-m", "sitl"]
    sitl_cmd = py + ["sitl", "--airframe", airframe, "--lockstep", "--bind", f"{HOST}:{p_sitl}", "--autopilot",
                     f"{sitl_peer[0]}:{sitl_peer[1]}", "--control-port", str(p_ctl), "--duration", f"{duration_s:g}",
                     "--seed", str(seed), "--timeout", "60", "--log", str(log), *keyarg]
    parm = tmp / f"{name}.parm"
    parm.write_text("".join(f"{k} {v}\n" for k, v in ({"EKF_SETTLE_S": 1.0} | (params or {})).items()))
    if resend_s is not None:
        sitl_cmd += ["--resend", f"{resend_s:g}"]
    ap_cmd = py + ["autopilot", "--airframe", airframe, "--no-gcs", "--bind", f"{HOST}:{p_ap}", "--sitl",
                   f"{ap_peer[0]}:{ap_peer[1]}", "--timeout", "5", "--json", "--params", str(parm), *keyarg]
    if relay_obj:
        relay_obj.start()
    ap = subprocess.Popen(ap_cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp)
    sitl = subprocess.Popen(sitl_cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=tmp)
    sitl_lines, ap_lines = [], []
    up = {"sitl": threading.Event(), "ap": threading.Event()}
    readers = [threading.Thread(target=_read_lines, args=(sitl.stderr, sitl_lines, up["sitl"], "control port"),
                                daemon=True),
               threading.Thread(target=_read_lines, args=(ap.stderr, ap_lines, up["ap"], "link"), daemon=True)]
    for r in readers:
        r.start()
    result = {"relay": relay_obj, "attack": None}
    try:
        if attack is not None:
            assert up["sitl"].wait(120) and up["ap"].wait(120), "the processes did not start"
            result["attack"] = attack({"sitl": p_sitl, "autopilot": p_ap, "control": p_ctl}, token)
        sitl.wait(timeout=300)
        ap_out, _ = ap.communicate(timeout=60)
    finally:
        stop(sitl)
        stop(ap)
        if relay_obj:
            relay_obj.close()
        for r in readers:
            r.join(5.0)
    err = "".join(sitl_lines)
    assert sitl.returncode == 0, err + "".join(ap_lines)
    assert ap.returncode == 0, "".join(ap_lines)
    last = [ln for ln in sitl_lines if "; link {" in ln][-1]
    result["sitl"] = json.loads(last.split("; link ", 1)[1].split("; control ", 1)[0])
    result["control"] = json.loads(last.split("; control ", 1)[1])
    result["autopilot"] = json.loads(ap_out.strip().splitlines()[-1])
    with np.load(log) as data:
        result["truth"] = {k: data[k] for k in data.files}
    return result


def truth_equal(a: dict, b: dict) -> list[str]:
    """Keys whose arrays differ between two truth logs (empty: bit-identical)."""
    if a.keys() != b.keys():
        return sorted(set(a) ^ set(b))
    return [k for k in a if not np.array_equal(a[k], b[k])]
