"""Tests of the airframe files and their validating loader (autopilot/interface/airframe.py)."""

import dataclasses
import math
import re
import shutil

import numpy as np
import pytest

from autopilot.interface.airframe import (
    SCHEMA,
    SECTION_CLASSES,
    AirframeError,
    airframes_dir,
    formation_mass_geometry,
    list_airframes,
    load_airframe,
    with_overrides,
)

G_M_S2 = 9.80665


def _variant(tmp_path, pattern, replacement, name="hale10"):
    """Write the shipped airframe ``name`` with the one line matching ``pattern`` replaced; return the path."""
    text = (airframes_dir() / f"{name}.toml").read_text()
    new, count = re.subn(pattern, replacement, text, count=1, flags=re.M)
    assert count == 1, f"pattern {pattern!r} not found"
    path = tmp_path / f"{name}_variant.toml"
    path.write_text(new)
    return path


def _formation(n, base="hale10"):
    """Variant of ``base`` with n aircraft (root per docs/conventions.md, crank at the outer joint)."""
    main = (n - 1) // 2 + 1
    right = min(main + 1, n)
    return with_overrides(load_airframe(base), {
        "formation.n_aircraft": n,
        "formation.main_aircraft": main,
        "formation.right_pitch_reference": right,
        "formation.gps_aircraft": sorted({main, right}),
        "wing.crank_semispan_fraction": (n - 2) / n if n >= 3 else 0.8,
    })


@pytest.mark.parametrize("name, n, root", [("hale10", 10, 4), ("demo3", 3, 1)])
def test_shipped_airframes_load(name, n, root):
    af = load_airframe(name)
    assert af.name == name
    assert af.n == n
    assert af.root_index == root == (n - 1) // 2
    assert af.source == airframes_dir() / f"{name}.toml"
    assert len(af.config_hash) == 64
    assert name in list_airframes()
    assert load_airframe(af.source) == af


def test_dataclasses_mirror_schema():
    for section, cls in SECTION_CLASSES.items():
        assert [f.name for f in dataclasses.fields(cls)] == list(SCHEMA[section]), section
    for keys in SCHEMA.values():
        for key, spec in keys.items():
            assert spec.unit and spec.doc, key


def test_si_properties():
    af = load_airframe("hale10")
    assert af.actuators.limit_rad == pytest.approx(math.radians(20.0))
    assert af.actuators.rate_limit_rad_s == pytest.approx(math.radians(30.0))
    assert af.wing.outer_dihedral_rad == pytest.approx(math.radians(2.5))
    assert af.sensors.gyro_noise_rad_s == pytest.approx(math.radians(0.1))
    assert af.sensors.mag_noise_t == pytest.approx(5e-7)


REFUSALS = [
    # (pattern, replacement, dotted key, reason fragment)
    (r"^chord_m = .*$", "chord_m = 3.2245\nchrod_m = 3.2245", "wing.chrod_m", "did you mean 'chord_m'"),
    (r"^\[joint\]", "[joints]", "joints", "unknown section"),
    (r"^chord_m = .*$", "", "wing.chord_m", "missing required key"),
    (r"^\[joint\]\nchord_fraction = .*$", "", "joint", "missing required section"),
    (r"^mass_kg = .*$", 'mass_kg = "heavy"', "mass.mass_kg", "wrong type"),
    (r"^mass_kg = .*$", "mass_kg = true", "mass.mass_kg", "wrong type"),
    (r"^n_aircraft = .*$", "n_aircraft = 10.0", "formation.n_aircraft", "wrong type"),
    (r"^gps_aircraft = .*$", "gps_aircraft = [5, 5]", "formation.gps_aircraft", "distinct"),
    (r"^mass_kg = .*$", "mass_kg = -408.99", "mass.mass_kg", "non-physical"),
    (r"^chord_m = .*$", "chord_m = 0.0", "wing.chord_m", "non-physical"),
    (r"^n_aircraft = .*$", "n_aircraft = 0", "formation.n_aircraft", "non-physical"),
    (r"^n_aircraft = .*$", "n_aircraft = -1", "formation.n_aircraft", "non-physical"),
    (r"^cg_chord_fraction = .*$", "cg_chord_fraction = 1.5", "mass.cg_chord_fraction", "non-physical"),
    (r"^main_aircraft = .*$", "main_aircraft = 11", "formation.main_aircraft", "non-physical"),
    (r"^main_aircraft = .*$", "main_aircraft = 0", "formation.main_aircraft", "non-physical"),
    (r"^gps_aircraft = .*$", "gps_aircraft = [5, 11]", "formation.gps_aircraft", "non-physical"),
    (r"^gyro_noise_deg_s = .*$", "gyro_noise_deg_s = -0.1", "sensors.gyro_noise_deg_s", "non-physical"),
    (r"^limit_deg = .*$", "limit_deg = 0.0", "actuators.limit_deg", "non-physical"),
    (r"^thrust_max_n = .*$", "thrust_max_n = 0.0", "engine.thrust_max_n", "non-physical"),
    (r"^damping = .*$", "damping = 0.0", "actuators.damping", "non-physical"),
    (r"^cd0 = .*$", "cd0 = nan", "wing.cd0", "finite"),
    (r"^span_m = 21.*$", "span_m = inf", "wing.span_m", "finite"),
    (r"^lift_coefficient = .*$", "lift_coefficient = 1.5", "design_point.lift_coefficient", "wing.cl_max"),
    (r"^izz_kg_m2 = .*$", "izz_kg_m2 = 20000.0", "mass.ixx_kg_m2", "inertia"),
]


@pytest.mark.parametrize("pattern, replacement, dotted, reason", REFUSALS)
def test_refusals_name_file_key_and_reason(tmp_path, pattern, replacement, dotted, reason):
    path = _variant(tmp_path, pattern, replacement)
    with pytest.raises(AirframeError) as info:
        load_airframe(path)
    message = str(info.value)
    assert path.name in message
    assert f": {dotted}" in message
    assert reason in message


def test_toml_syntax_error_names_file_line_and_column(tmp_path):
    path = _variant(tmp_path, r"^span_m = 21.527", "span_m = = 21.527")
    line = next(i for i, s in enumerate(path.read_text().splitlines(), 1) if s.startswith("span_m = = "))
    with pytest.raises(AirframeError, match="TOML syntax error") as info:
        load_airframe(path)
    assert path.name in str(info.value)
    assert f"line {line}, column" in str(info.value)


def test_int_accepted_for_float_and_normalised(tmp_path):
    path = _variant(tmp_path, r"^altitude_m = 20000.0", "altitude_m = 20000")
    af = load_airframe(path)
    assert isinstance(af.design_point.altitude_m, float)
    assert af.config_hash == load_airframe("hale10").config_hash


def test_config_hash_tracks_values_not_comments(tmp_path):
    base = load_airframe("hale10").config_hash
    commented = _variant(tmp_path, r"^(chord_m = 3.2245)\s.*$", r"# a new comment\n\1      # another comment")
    assert load_airframe(commented).config_hash == base
    changed = _variant(tmp_path, r"^chord_m = 3.2245", "chord_m = 3.2246")
    assert load_airframe(changed).config_hash != base
    af = load_airframe("hale10")
    assert with_overrides(af, {"wing.chord_m": 3.2245}).config_hash == base
    assert with_overrides(af, {"wing.chord_m": 3.3}).config_hash != base


def test_overrides_are_validated():
    af = load_airframe("hale10")
    with pytest.raises(AirframeError, match=r"formation\.n_aircraft: non-physical"):
        with_overrides(af, {"formation.n_aircraft": 0})
    with pytest.raises(AirframeError, match=r"formation\.main_aircraft: non-physical"):
        with_overrides(af, {"formation.n_aircraft": 4})
    with pytest.raises(AirframeError, match=r"wing\.spam_m: unknown key.*span_m"):
        with_overrides(af, {"wing.spam_m": 1.0})
    with pytest.raises(AirframeError, match=r"wings\.span_m: unknown section"):
        with_overrides(af, {"wings.span_m": 1.0})


def test_unknown_name_and_params_dir_override(tmp_path, monkeypatch):
    with pytest.raises(AirframeError, match="did you mean 'hale10'"):
        load_airframe("hale1")
    (tmp_path / "airframes").mkdir()
    shutil.copy(airframes_dir() / "demo3.toml", tmp_path / "airframes" / "mine.toml")
    monkeypatch.setenv("MBA_PARAMS_DIR", str(tmp_path))
    assert list_airframes() == ["mine"]
    assert load_airframe("mine").source == tmp_path / "airframes" / "mine.toml"


@pytest.mark.parametrize("n", [1, 2, 3, 10])
def test_mass_geometry_of_n_aircraft(n):
    af = _formation(n)
    geo = formation_mass_geometry(af)
    span, mass = 21.527, 408.99
    assert geo["mass"].shape == (n,)
    assert geo["mass"].sum() == pytest.approx(n * mass)
    assert geo["inertia"].shape == (n, 3, 3)
    np.testing.assert_allclose(geo["inertia"][-1], np.diag([12000.0, 2200.0, 14000.0]))
    for side in ("joint_left", "joint_right"):
        assert geo[side].shape == (n, 3)
        np.testing.assert_allclose(geo[side][:, 0], -(0.25 - 0.20) * 3.2245)
    # every wing keeps its span; the left tip is left of the CG
    np.testing.assert_allclose(np.linalg.norm(geo["joint_right"] - geo["joint_left"], axis=1), span)
    assert np.all(geo["joint_left"][:, 1] < 0.0) and np.all(geo["joint_right"][:, 1] > 0.0)
    # flat neighbours: joint points coincide, so CG-to-CG offset = right joint of k - left joint of k+1
    flat = np.flatnonzero(geo["wing_roll_rad"] == 0.0)
    for k in range(n - 1):
        if k in flat and k + 1 in flat:
            np.testing.assert_allclose(geo["joint_right"][k] - geo["joint_left"][k + 1], [0.0, span, 0.0],
                                       atol=1e-12)
    expected_flat = n if n < 3 else n - 2
    assert flat.size == expected_flat


def test_outer_dihedral_tilts_outer_tips_up():
    geo = formation_mass_geometry(load_airframe("hale10"))
    half, gamma = 21.527 / 2, math.radians(2.5)
    np.testing.assert_allclose(geo["joint_right"][0, 1:], [half * math.cos(gamma), half * math.sin(gamma)])
    np.testing.assert_allclose(geo["joint_left"][0, 1:], [-half * math.cos(gamma), -half * math.sin(gamma)])
    np.testing.assert_allclose(geo["joint_left"][9, 1:], [-half * math.cos(gamma), half * math.sin(gamma)])
    np.testing.assert_allclose(geo["joint_right"][9, 1:], [half * math.cos(gamma), -half * math.sin(gamma)])
    np.testing.assert_allclose(geo["wing_roll_rad"][[0, 9]], [gamma, -gamma])
    # the outer tips of the formation stand higher (more negative z) than the inner joints
    assert geo["joint_left"][0, 2] < 0.0 < geo["joint_right"][0, 2]


def test_crank_inside_an_aircraft_is_not_implemented():
    af = with_overrides(_formation(3), {"wing.crank_semispan_fraction": 0.8})
    with pytest.raises(NotImplementedError, match="crank"):
        formation_mass_geometry(af)
    flat = formation_mass_geometry(with_overrides(af, {"wing.outer_dihedral_deg": 0.0}))
    assert np.all(flat["wing_roll_rad"] == 0.0)


def test_product_of_inertia_sign():
    af = with_overrides(load_airframe("hale10"), {"mass.ixz_kg_m2": 150.0})
    inertia = formation_mass_geometry(af)["inertia"][4]
    assert inertia[0, 2] == inertia[2, 0] == -150.0
    assert inertia[0, 1] == inertia[1, 2] == 0.0


def test_hale10_matches_paper_table_1():
    af = load_airframe("hale10")
    ref = af.reference
    total_span_m = af.n * af.wing.span_m
    area_m2 = total_span_m * af.wing.chord_m
    assert total_span_m == pytest.approx(ref.total_span_m, rel=1e-4)
    assert total_span_m**2 / area_m2 == pytest.approx(66.76, rel=1e-3)
    assert ref.aspect_ratio == 66.76
    assert af.n * af.mass.mass_kg == pytest.approx(ref.total_mass_kg, rel=1e-9)
    assert af.design_point.lift_coefficient == pytest.approx(0.9 * af.wing.cl_max, rel=1e-3)
    # the paper's ambiguity noted in hale10.toml: its weight needs C_L = 1.183 at rho(20 km) = 0.08891
    q_pa = 0.5 * 0.08891 * af.design_point.airspeed_m_s**2
    assert ref.total_mass_kg * G_M_S2 / (q_pa * area_m2) == pytest.approx(1.183, abs=5e-4)


def test_demo3_is_scaled_from_hale10():
    hale, demo = load_airframe("hale10"), load_airframe("demo3")
    assert demo.reference is None
    s = demo.wing.span_m / hale.wing.span_m
    m = demo.mass.mass_kg / hale.mass.mass_kg
    for section, key, power in [("horizontal_tail", "area_m2", 2), ("horizontal_tail", "span_m", 1),
                                ("horizontal_tail", "arm_m", 1), ("vertical_tail", "area_m2", 2),
                                ("vertical_tail", "height_m", 1), ("vertical_tail", "arm_m", 1)]:
        ratio = getattr(getattr(demo, section), key) / getattr(getattr(hale, section), key)
        assert ratio == pytest.approx(s**power, rel=1e-3), f"{section}.{key}"
    for key in ("ixx_kg_m2", "iyy_kg_m2", "izz_kg_m2"):
        assert getattr(demo.mass, key) / getattr(hale.mass, key) == pytest.approx(m * s**2, rel=1e-3), key
    q_pa = 0.5 * 1.2075 * demo.design_point.airspeed_m_s**2
    assert demo.mass.mass_kg * G_M_S2 / (q_pa * demo.wing.span_m * demo.wing.chord_m) == pytest.approx(
        demo.design_point.lift_coefficient, rel=1e-3)
    geo = formation_mass_geometry(demo)
    np.testing.assert_allclose(geo["wing_roll_rad"], [math.radians(2.5), 0.0, -math.radians(2.5)])
