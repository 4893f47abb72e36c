"""Regenerate ``mba_dialect.py`` from ``mba.xml`` with pymavlink's mavgen (MAVLink 2, Python).

``mba.xml`` includes ``common.xml``; mavgen resolves includes next to the including file, so the dialect
is copied into a temporary directory together with the message definitions that ship with pymavlink
(``pymavlink/dialects/v20`` of a wheel, ``message_definitions/v1.0`` of a source checkout) and generated
there. Run ``python -m autopilot.interface.mavlink.generate`` after editing ``mba.xml`` and commit both files.
"""

from __future__ import annotations

import contextlib
import io
import shutil
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
XML = HERE / "mba.xml"
DIALECT = HERE / "mba_dialect.py"


def definitions_dir() -> Path:
    """Directory of pymavlink's own ``common.xml`` (and the files it includes)."""
    import pymavlink

    root = Path(pymavlink.__file__).resolve().parent
    for d in (root / "dialects" / "v20", root / "message_definitions" / "v1.0",
              root.parent / "message_definitions" / "v1.0"):
        if (d / "common.xml").is_file():
            return d
    raise FileNotFoundError(f"common.xml not found under {root}: is pymavlink installed with its definitions?")


def generate(output: Path = DIALECT, xml: Path = XML) -> Path:
    """Run mavgen (validating against its schema) on ``xml``; write the Python module ``output``."""
    from pymavlink.generator import mavgen, mavparse

    output = Path(output).resolve()
    with tempfile.TemporaryDirectory() as tmp:
        for f in definitions_dir().glob("*.xml"):
            shutil.copy(f, tmp)
        shutil.copy(xml, Path(tmp) / "mba.xml")
        opts = mavgen.Opts(str(output.with_suffix("")), wire_protocol=mavparse.PROTOCOL_2_0,
                           language="Python3", validate=True)
        log = io.StringIO()
        try:
            with contextlib.redirect_stdout(log):
                ok = mavgen.mavgen(opts, [str(Path(tmp) / "mba.xml")])
        except SystemExit as e:  # mavgen exits on schema violations
            raise RuntimeError(f"mavgen rejected {xml}: {e}") from None
    if not ok:
        raise RuntimeError(f"mavgen failed on {xml}:\n{log.getvalue()}")
    return output


def main() -> int:
    """Regenerate the committed dialect module in place."""
    print(f"generated {generate()}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
