"""The design report's metric table: each bound judged from the summary's own figures."""

import math

from sitl.design import verdict as vd


def _summary(**kw):
    s = {"airframe": "x", "disk_margin_input": 0.6, "disk_margin_output": 0.2, "reduced_order": 61,
         "discrete_spectral_radius": 0.9999, "robust_peak": 3.0, "stage_times_s": {"total": 120.0},
         "turn_loop": {"s3": {"settle_s": 150.0, "overshoot_deg": 1.0, "yaw_rate_max_deg_s": 0.6},
                       "reversal": {"yaw_rate_max_deg_s": 0.63}},
         "envelope": [{"stable": True, "disk_margin_input": 0.55}, {"stable": True, "disk_margin_input": 0.51}],
         "lqr_baseline": {"disk_margin_input": 0.57, "disk_margin_output": 0.43}}
    s.update(kw)
    return s


def _status(rows, name):
    return next(r.status for r in rows if r.metric == name)


def test_a_design_within_every_bound_passes_and_the_small_gain_figure_is_not_judged():
    rows = vd.rows(_summary())
    assert vd.verdict(rows).startswith("PASS")
    assert _status(rows, "robust_peak") == "INFO" and _status(rows, "disk_margin_output") == "INFO"
    assert "| PASS |" in vd.markdown(_summary())


def test_each_bound_fails_on_its_own_side():
    cases = {"disk_margin_input": 0.49, "reduced_order": 62, "discrete_spectral_radius": 1.0,
             "stage_times_s": {"total": 301.0}}
    for key, value in cases.items():
        rows = vd.rows(_summary(**{key: value}))
        name = "design_wall_s" if key == "stage_times_s" else key
        assert _status(rows, name) == "FAIL", key
        assert vd.verdict(rows).startswith("FAIL") and name in vd.verdict(rows)
    env = [{"stable": False, "disk_margin_input": 0.7}, {"stable": True, "disk_margin_input": 0.45}]
    rows = vd.rows(_summary(envelope=env))
    assert _status(rows, "envelope_stable_fraction") == "FAIL"
    assert _status(rows, "envelope_disk_margin_input_min") == "FAIL"


def test_an_s3_that_never_settles_fails_and_missing_figures_are_not_judged():
    s = _summary(turn_loop={"s3": {"settle_s": None, "overshoot_deg": 1.0, "yaw_rate_max_deg_s": 0.6}})
    m = vd.metrics(s)
    assert math.isinf(m["s3_settle_s"]) and _status(vd.rows(s), "s3_settle_s") == "FAIL"
    rows = vd.rows(_summary(envelope=None, turn_loop=None))
    assert _status(rows, "envelope_stable_fraction") == "n/a" and _status(rows, "s3_settle_s") == "n/a"
