"""Shared set-up of the test rooms: the helper modules of ``tests/helpers`` (flight harness, ground
station, processes, independent references) are importable from every room."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))
