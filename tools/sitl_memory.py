"""Resident memory of the SITL process during a ``mba fly`` run (the truth log's memory, issue 16).

``python tools/sitl_memory.py [--airframe demo3] [--duration 600] [--out DIR]`` flies the demo mission
headless and samples the SITL child's VmRSS every 5 s of wall time; it prints the samples (wall s, MiB)
and the truth log's size. Linux only (reads /proc).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def rss_mib(pid: int) -> float | None:
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    return int(text.split("VmRSS:")[1].split()[0]) / 1024.0


def sitl_child(parent: int, out: Path) -> int | None:
    """PID of the ``mba sitl`` child of ``parent`` writing into ``out``."""
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            stat = (p / "stat").read_text()
            cmd = (p / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == parent and b"sitl" in cmd[2:4] and str(out).encode() in b" ".join(cmd):
            return int(p.name)
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--airframe", default="demo3")
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--out", help="run folder (default: a temporary one)")
    a = ap.parse_args()
    out = Path(a.out or tempfile.mkdtemp(prefix="sitl_memory_"))
    fly = subprocess.Popen([sys.executable, "-m", "sitl", "fly", "--airframe", a.airframe, "--duration",
                            f"{a.duration:g}", "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0, sitl, samples = time.monotonic(), None, []
    while fly.poll() is None:
        sitl = sitl or sitl_child(fly.pid, out)
        m = rss_mib(sitl) if sitl else None
        if m is not None:
            samples.append((time.monotonic() - t0, m))
        time.sleep(5.0)
    for t, m in samples:
        print(f"{t:7.1f} s  {m:8.1f} MiB")
    logs = [p for p in out.glob("truth.*") if p.is_file()]
    print(f"fly exit {fly.returncode}; truth log {', '.join(f'{p.name} {p.stat().st_size / 1e6:.1f} MB' for p in logs)}")
    return fly.returncode


if __name__ == "__main__":
    sys.exit(main())
