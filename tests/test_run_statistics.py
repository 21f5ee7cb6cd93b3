"""cleanrl_marl.run_statistics: intervals, tests and verdicts on values whose answer is known."""

import math

import numpy as np
import pytest

pytest.importorskip("scipy")
from cleanrl_marl.run_statistics import (  # noqa: E402
    TESTS, Verdict, detectable_difference, judge_claims, mean_band, mean_ci, one_sample_test, parse_claim, welch_test,
)
from cleanrl_marl.summaries import Curve  # noqa: E402

T_975_DOF2 = 4.302652729911275  # the 97.5% quantile of Student's t with 2 degrees of freedom


def test_mean_ci_is_the_mean_and_the_t_half_width():
    mean, half = mean_ci([1.0, 2.0, 3.0])  # standard deviation 1
    assert mean == 2.0 and half == pytest.approx(T_975_DOF2 / math.sqrt(3))
    assert math.isnan(mean_ci([5.0])[1])


def test_mean_band_interpolates_runs_logged_at_other_steps():
    coarse = Curve(np.array([0, 10, 20]), np.array([0.0, 10.0, 20.0]), np.ones(3))
    fine = Curve(np.arange(0, 25, 5), np.arange(0, 25, 5) + 2.0, np.ones(5))
    band = mean_band([coarse, fine])
    np.testing.assert_array_equal(band.steps, [0, 10, 20])
    np.testing.assert_allclose(band.mean, [1.0, 11.0, 21.0])


@pytest.mark.parametrize("test", ["welch", "bootstrap"])
def test_verdicts_held_not_held_and_not_separable(test):
    judge = TESTS[test]
    high, low = [10.0, 10.5, 9.5, 10.2], [5.0, 5.5, 4.5, 5.2]
    assert judge(high, low).verdict == "held"
    assert judge(low, high).verdict == "not held"
    overlapping = judge([1.0, 3.0, 2.0, 5.0], [2.0, 1.5, 4.0, 3.0])
    assert overlapping.verdict == "not separable at this budget"
    assert overlapping.low < 0 < overlapping.high
    assert judge([1.0], [0.0, 0.5]).verdict == "not separable at this budget"


def test_welch_matches_scipy_and_its_interval_is_centered_on_the_difference():
    from scipy import stats

    a, b = [3.0, 4.0, 5.0, 4.5], [1.0, 2.5, 2.0]
    comparison = welch_test(a, b)
    assert comparison.p_value == pytest.approx(stats.ttest_ind(a, b, equal_var=False).pvalue)
    assert (comparison.low + comparison.high) / 2 == pytest.approx(np.mean(a) - np.mean(b))


def test_the_detectable_difference_is_rejected_with_80_percent_power():
    from scipy import stats

    n, sd = 20, 3.0
    se = sd * math.sqrt(2 / n)
    difference = detectable_difference(se, 2 * n - 2)
    assert 2.80 * se < difference < 2.90 * se  # (z_0.975 + z_0.8) se, a little more for t on 38 dof
    rng = np.random.default_rng(0)
    a = rng.normal(difference, sd, (4000, n))
    b = rng.normal(0.0, sd, (4000, n))
    rejected = np.mean(stats.ttest_ind(a, b, axis=1, equal_var=False).pvalue < 0.05)
    assert abs(rejected - 0.8) < 0.025, rejected
    half = rng.normal(difference / 2, sd, (4000, n))  # half that difference is missed most of the time
    assert np.mean(stats.ttest_ind(half, b, axis=1, equal_var=False).pvalue < 0.05) < 0.4


def test_a_not_separable_verdict_says_what_the_runs_could_have_detected():
    comparison = welch_test([1.0, 2.0, 3.0, 4.0], [1.5, 2.5, 3.5, 2.0])
    text = str(Verdict("A > B", "panel", comparison))
    assert "not separable" in text and f"detect a difference of {comparison.detectable:.2f} or more" in text
    held = str(Verdict("A > B", "panel", welch_test([10.0, 11.0, 12.0], [1.0, 2.0, 3.0])))
    assert "held" in held and "detect" not in held


def test_one_sample_tests_of_identical_values_are_exact():
    assert one_sample_test([-2.0, -2.0, -2.0], 0.0).p_value == 0.0  # the difference is exact: significant
    assert one_sample_test([-2.0, -2.0, -2.0], -2.0).p_value == 1.0  # unless it is 0


def test_bad_claims_are_named():
    with pytest.raises(ValueError, match="bad claim 'matd3'"):
        parse_claim("matd3")
    with pytest.raises(ValueError, match="bad claim '0>1': both sides are numbers"):
        parse_claim("0>1")
    assert parse_claim(" m2atd3 > matd3 ") == ("m2atd3", "matd3")


def test_claims_are_judged_on_each_panel_s_final_values():
    finals = {"task a": {"MATD3": [10.0, 10.5, 9.5], "MADDPG": [5.0, 5.5, 4.5]},
              "task b": {"MATD3": [1.0, 3.0, 2.0], "MADDPG": [2.0, 1.5, 4.0]}}
    verdicts, not_judged = judge_claims(["matd3>maddpg", "matd3>0", "mastd3>matd3"], finals,
                                        display_names={"matd3": "MATD3", "maddpg": "MADDPG"})
    by_claim = {(v.claim, v.panel): v.comparison for v in verdicts}
    assert by_claim["MATD3 > MADDPG", "task a"].verdict == "held"
    assert by_claim["MATD3 > MADDPG", "task b"].verdict == "not separable at this budget"
    assert by_claim["MATD3 > 0", "task a"].test == "one-sample t" and by_claim["MATD3 > 0", "task a"].mean_b == 0.0
    assert not_judged == ["claim 'mastd3>matd3': no line labelled ['mastd3'] (lines: ['maddpg', 'matd3'])"]
    # "value > line" is the line's test turned around: the difference of 0 - line, its interval mirrored
    (below,), _ = judge_claims(["0>maddpg"], {"p": finals["task a"]})
    line = one_sample_test(finals["task a"]["MADDPG"], 0.0)
    assert (below.comparison.low, below.comparison.high) == (-line.high, -line.low)
    assert below.claim == "0 > maddpg" and below.comparison.verdict == "not held"
    with pytest.raises(ValueError, match="no line labelled"):
        judge_claims(["mastd3>matd3"], finals, strict=True)
    with pytest.raises(ValueError, match="unknown test 'ttest'"):
        judge_claims([], finals, test="ttest")
