"""Autopilot parameters: definitions, validation, .parm files refused with file, line and reason."""

import pytest

from autopilot.params import BY_NAME, DEFINITIONS, ParamError, ParamStore, reference_markdown


def test_definitions_are_complete_and_consistent():
    names = [p.name for p in DEFINITIONS]
    assert len(names) == len(set(names))
    for p in DEFINITIONS:
        assert 1 <= len(p.name) <= 16 and p.name.upper() == p.name
        assert p.min <= p.default <= p.max and p.unit and p.description
    table = reference_markdown()
    assert all(f"`{n}`" in table for n in names)


def test_out_of_range_and_non_finite_values_are_refused_and_change_nothing():
    s = ParamStore()
    old = s["BANK_LIM"]
    for bad in (100.0, -1.0, float("nan"), "abc"):
        with pytest.raises(ParamError):
            s.set("BANK_LIM", bad)
        assert s["BANK_LIM"] == old
    with pytest.raises(ParamError, match="integer"):
        s.set("FS_GCS_ACTION", 1.5)
    with pytest.raises(ParamError, match="unknown"):
        s.set("NO_SUCH_PARAM", 1.0)
    assert s.set("BANK_LIM", 1.5) == 1.5 and s.si("BANK_LIM") == pytest.approx(1.5 * 3.141592653589793 / 180)


def test_parm_round_trip_and_refusal(tmp_path):
    s = ParamStore()
    s.set("LOITER_RAD", 4000.0)
    path = tmp_path / "saved.parm"
    s.save_parm(path)
    t = ParamStore()
    assert t.load_parm(path) == len(DEFINITIONS)
    assert t["LOITER_RAD"] == 4000.0
    bad = tmp_path / "bad.parm"
    bad.write_text("# comment\nLOITER_RAD 5000\nBANK_LIM 99\n")
    with pytest.raises(ParamError) as err:
        t.load_parm(bad)
    assert str(err.value).startswith(f"{bad}:3: BANK_LIM") and "outside" in str(err.value)
    assert t["LOITER_RAD"] == 4000.0  # the good line before the bad one was not applied
    bad.write_text("LOITER_RAD\n")
    with pytest.raises(ParamError, match=":1: expected 'NAME VALUE'"):
        t.load_parm(bad)
    assert BY_NAME["SYSID_THISMAV"].default == 1


def test_readme_parameter_reference_is_the_generated_one():
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    assert reference_markdown() in readme, "regenerate the README table: python -m autopilot.params"


def test_an_airframe_defaults_file_applies_over_the_built_in_defaults_and_the_state_file_over_it(tmp_path):
    """params/airframes/NAME.parm (as ArduPilot SITL's default_params/<frame>.parm): the vehicle built for
    hale10 reads its file (read back here from the file itself), an airframe without one the built-in defaults, and
    the state folder's params.parm wins over both."""
    from autopilot.interface.airframe import load_airframe
    from autopilot.params import airframe_defaults_path
    from autopilot.process import build_vehicle

    path = airframe_defaults_path("hale10")
    shipped = ParamStore().read_parm(path)
    assert shipped, f"{path} sets nothing"
    assert any(ParamStore()[k] != v for k, v in shipped.items())  # it changes something
    hale = ParamStore.for_airframe("hale10")
    assert all(hale[k] == v for k, v in shipped.items())
    assert ParamStore.for_airframe("no_such_airframe").values == ParamStore().values  # no file: built-ins
    name, value = next(iter(shipped.items()))
    state = tmp_path / "state"
    state.mkdir()
    (state / "params.parm").write_text(f"{name} {BY_NAME[name].min}\n")
    v = build_vehicle(load_airframe("hale10"), state_dir=state)
    assert v.params[name] == BY_NAME[name].min
    assert all(v.params[k] == x for k, x in shipped.items() if k != name)


def test_a_bad_airframe_defaults_file_is_refused_with_file_and_line(tmp_path, monkeypatch):
    (tmp_path / "airframes").mkdir()
    (tmp_path / "airframes" / "x.parm").write_text("# comment\nTECS_SPDWEIGHT 7\n")
    monkeypatch.setenv("MBA_PARAMS_DIR", str(tmp_path))
    with pytest.raises(ParamError, match=r"x\.parm:2: .*TECS_SPDWEIGHT"):
        ParamStore.for_airframe("x")
