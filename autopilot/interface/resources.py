"""What a process has used of the machine, for its final statistics and the benchmarks."""

from __future__ import annotations

import resource
import sys


def peak_rss_mib() -> float:
    """Peak resident set size of this process so far (MiB): ``getrusage``'s ``ru_maxrss``, which Linux gives
    in KiB and macOS in bytes."""
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / (1024.0 * 1024.0) if sys.platform == "darwin" else rss / 1024.0
