"""Atomic writes: a failed write leaves the old file as it was and no temporary file behind."""

import pytest

from autopilot.interface.atomic import atomic_write


def test_failed_write_changes_nothing(tmp_path):
    target = tmp_path / "f.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_write(target, "w") as fh:
            fh.write("half")
            raise RuntimeError("disk full")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.txt"]
    with atomic_write(target, "w") as fh:
        fh.write("new")
    assert target.read_text() == "new" and oct(target.stat().st_mode & 0o777) == "0o644"
