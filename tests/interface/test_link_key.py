"""The per-run link key file (autopilot/interface/link_key.py): written 0600, read back, and refused with
the file and the reason when it is readable by others, empty or not a token."""

import os
import re

import pytest

from autopilot.interface.link_key import LinkKeyError, load_link_key, new_link_token, write_link_key


def test_round_trip_and_mode(tmp_path):
    path = tmp_path / "link.key"
    token = write_link_key(path)
    assert 0 < token < 1 << 64 and load_link_key(path) == token
    assert os.stat(path).st_mode & 0o777 == 0o600
    assert len({new_link_token() for _ in range(100)}) == 100  # random, not a counter


@pytest.mark.parametrize("content, reason", [("", "line 1"), ("0" * 16, "nonzero"), ("xyz\n", "hexadecimal"),
                                             ("1" * 17, "16 hexadecimal")])
def test_bad_content_is_refused(tmp_path, content, reason):
    path = tmp_path / "bad.key"
    path.write_text(content)
    path.chmod(0o600)
    with pytest.raises(LinkKeyError, match=re.escape(str(path)) + ".*" + reason):
        load_link_key(path)


def test_a_key_others_can_read_is_refused(tmp_path):
    path = tmp_path / "open.key"
    write_link_key(path)
    path.chmod(0o644)
    with pytest.raises(LinkKeyError, match="mode 0644 lets group or others"):
        load_link_key(path)
    with pytest.raises(LinkKeyError, match="cannot open"):
        load_link_key(tmp_path / "missing.key")
    with pytest.raises(LinkKeyError, match="not a regular file"):
        load_link_key(tmp_path)
