"""Statistics over runs, for the figures and their verdicts (cleanrl_marl.plots draws them).

- :func:`mean_ci`, :func:`mean_band`: the mean over runs with its t-interval, of one value or along a curve;
- :func:`welch_test`, :func:`bootstrap_test`, :func:`one_sample_test`: a :class:`Comparison` of two groups of
  final values (or one against a number): the difference's confidence interval, a two-sided p-value and, for
  the t-tests, the difference the runs detect with :data:`POWER` (:func:`detectable_difference`);
- :func:`judge_claims`: claims "A > B" on each panel's final values, each a :class:`Verdict`: held, not held, or
  not separable at this budget (with what the runs could have detected).

scipy is imported only where a test or an interval needs it (``pip install -e .[plots]``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from cleanrl_marl.summaries import Curve, as_number

CONFIDENCE = 0.95


def mean_ci(values: Sequence[float], confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The mean and the half-width of its t-interval (nan with fewer than 2 values)."""
    from scipy import stats

    values = np.asarray(values, dtype=np.float64)
    if len(values) < 2:
        return float(values.mean()), float("nan")
    half_width = stats.t.ppf(0.5 + confidence / 2, len(values) - 1) * values.std(ddof=1) / math.sqrt(len(values))
    return float(values.mean()), float(half_width)


@dataclass
class Comparison:
    """The test of "A > B" on two groups of final values: means, the difference's CI, a two-sided p-value."""

    test: str
    mean_a: float
    mean_b: float
    low: float  # CI of mean_a - mean_b
    high: float
    p_value: float
    confidence: float = CONFIDENCE
    detectable: float = math.nan  # the difference the test detects with POWER at its level (t-tests; else nan)

    @property
    def verdict(self) -> str:
        """"held" or "not held" when the difference is significant, else "not separable at this budget"."""
        if not self.p_value < 1 - self.confidence:  # also when p is nan (fewer than 2 runs)
            return "not separable at this budget"
        return "held" if self.mean_a > self.mean_b else "not held"


POWER = 0.8


def detectable_difference(standard_error: float, dof: float, confidence: float = CONFIDENCE,
                          power: float = POWER) -> float:
    """The smallest true difference of means that a two-sided t-test at level 1 - ``confidence`` rejects
    with probability ``power``, for a difference estimated with ``standard_error`` on ``dof`` degrees of
    freedom: the d with P(|T| > t_crit) = power, T noncentral t with noncentrality d / standard_error."""
    from scipy import optimize, stats

    if not (standard_error > 0 and dof > 0):
        return math.nan
    critical = stats.t.ppf(0.5 + confidence / 2, dof)

    def shortfall(noncentrality: float) -> float:
        # scipy's noncentral t gives nan far in its upper tail, where the probability is 1
        upper = np.nan_to_num(stats.nct.sf(critical, dof, noncentrality), nan=1.0)
        lower = np.nan_to_num(stats.nct.cdf(-critical, dof, noncentrality), nan=0.0)
        return float(upper + lower - power)

    high = critical + 1.0
    while shortfall(high) < 0:
        high *= 2
    return float(optimize.brentq(shortfall, 0.0, high) * standard_error)


def welch_test(a: Sequence[float], b: Sequence[float], confidence: float = CONFIDENCE) -> Comparison:
    """Welch's t-test of the difference of means, with its Welch-Satterthwaite confidence interval."""
    from scipy import stats

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    difference = a.mean() - b.mean()
    if min(len(a), len(b)) < 2:
        return Comparison("Welch's t", a.mean(), b.mean(), math.nan, math.nan, math.nan, confidence)
    var_a, var_b = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    if var_a + var_b == 0:  # identical values within each group: the difference is exact
        p_value = 1.0 if difference == 0 else 0.0
        return Comparison("Welch's t", a.mean(), b.mean(), difference, difference, p_value, confidence)
    dof = (var_a + var_b) ** 2 / (var_a**2 / (len(a) - 1) + var_b**2 / (len(b) - 1))
    half_width = stats.t.ppf(0.5 + confidence / 2, dof) * math.sqrt(var_a + var_b)
    p_value = float(stats.ttest_ind(a, b, equal_var=False).pvalue)
    return Comparison("Welch's t", a.mean(), b.mean(), difference - half_width, difference + half_width, p_value,
                      confidence, detectable_difference(math.sqrt(var_a + var_b), dof, confidence))


def bootstrap_test(a: Sequence[float], b: Sequence[float], confidence: float = CONFIDENCE,
                   resamples: int = 10_000, seed: int = 0) -> Comparison:
    """A percentile bootstrap CI of the difference of means (each group resampled on its own).

    The p-value is twice the smaller share of resampled differences on either side of 0."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if min(len(a), len(b)) < 2:
        return Comparison("bootstrap", a.mean(), b.mean(), math.nan, math.nan, math.nan, confidence)
    rng = np.random.default_rng(seed)
    differences = (rng.choice(a, (resamples, len(a))).mean(1) - rng.choice(b, (resamples, len(b))).mean(1))
    low, high = np.quantile(differences, [0.5 - confidence / 2, 0.5 + confidence / 2])
    p_value = min(1.0, 2 * min(np.mean(differences <= 0), np.mean(differences >= 0)))
    return Comparison("bootstrap", a.mean(), b.mean(), float(low), float(high), float(p_value), confidence)


def one_sample_test(a: Sequence[float], value: float, confidence: float = CONFIDENCE) -> Comparison:
    """Student's one-sample t-test of "mean(a) differs from a fixed value", with the t-interval of the difference."""
    from scipy import stats

    a = np.asarray(a, dtype=np.float64)
    if len(a) < 2:
        return Comparison("one-sample t", a.mean(), value, math.nan, math.nan, math.nan, confidence)
    mean, half_width = mean_ci(a, confidence)
    p_value = float(stats.ttest_1samp(a, value).pvalue) if a.std() > 0 else float(mean == value)  # exact
    detectable = detectable_difference(a.std(ddof=1) / math.sqrt(len(a)), len(a) - 1, confidence)
    return Comparison("one-sample t", mean, value, mean - value - half_width, mean - value + half_width, p_value,
                      confidence, detectable)


TESTS = {"welch": welch_test, "bootstrap": bootstrap_test}


@dataclass
class Band:
    """A mean curve over runs with its pointwise confidence band."""

    steps: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    runs: int


def mean_band(curves: Sequence[Curve], confidence: float = CONFIDENCE,
              value_range: tuple[float, float] | None = None) -> Band:
    """The mean over runs at each step with a t-interval; runs logged at other steps are interpolated.

    The steps are those of the sparsest run, within the range every run covers. With `value_range` (where
    the values can lie, e.g. a rate's 0 to 1) the interval is cut to it: a t-interval over few runs of a
    rate reaches far past 1."""
    from scipy import stats

    if not curves:
        raise ValueError("no curves to average")
    start, end = max(c.steps[0] for c in curves), min(c.steps[-1] for c in curves)
    sparsest = min(curves, key=lambda c: len(c.steps))
    steps = sparsest.steps[(sparsest.steps >= start) & (sparsest.steps <= end)]
    values = np.stack([np.interp(steps, c.steps, c.values) for c in curves])
    mean = values.mean(0)
    if len(curves) < 2:
        return Band(steps, mean, mean.copy(), mean.copy(), 1)
    half_width = stats.t.ppf(0.5 + confidence / 2, len(curves) - 1) * values.std(0, ddof=1) / math.sqrt(len(curves))
    low, high = mean - half_width, mean + half_width
    if value_range is not None:
        low, high = np.clip(low, *value_range), np.clip(high, *value_range)
    return Band(steps, mean, low, high, len(curves))


@dataclass
class Verdict:
    """One claim on one panel and the test that judges it."""

    claim: str
    panel: str
    comparison: Comparison

    def __str__(self) -> str:
        c = self.comparison
        detail = (f"{c.test}, p = {c.p_value:.3g}; means {c.mean_a:.2f} vs {c.mean_b:.2f}, difference "
                  f"{c.mean_a - c.mean_b:+.2f} [{c.confidence:.0%} CI {c.low:+.2f}, {c.high:+.2f}]")
        if c.verdict.startswith("not separable") and math.isfinite(c.detectable):
            detail += (f"; these runs detect a difference of {c.detectable:.2f} or more with {POWER:.0%} power at "
                       f"the {1 - c.confidence:.0%} level")
        return f"{self.claim} on {self.panel}: {c.verdict} ({detail})"


def parse_claim(claim: str) -> tuple[str, str]:
    """``"m2atd3>matd3"`` -> ``("m2atd3", "matd3")``: the line that should be higher, and the other.

    One side may be a number (``"maddpg>0"``): the line against that value (a one-sample test)."""
    better, sep, worse = claim.partition(">")
    if not sep or not better.strip() or not worse.strip() or ">" in worse:
        raise ValueError(f"bad claim {claim!r}: expected A>B with A and B line labels (e.g. m2atd3>matd3)")
    if _number(better.strip()) is not None and _number(worse.strip()) is not None:
        raise ValueError(f"bad claim {claim!r}: both sides are numbers; one must be a line label")
    return better.strip(), worse.strip()


def _number(label: str) -> float | None:
    """A claim side that is a number (``"0"``), else None."""
    value = as_number(label)
    return value if math.isfinite(value) else None


def _claim_text(better: str, worse: str, display_names: Mapping[str, str] | None = None) -> str:
    name, _, value = worse.partition("=")
    if value and better.startswith(name + "="):  # "alpha=0.5>alpha=0.2" reads "alpha 0.5 > 0.2"
        return f"{name} {better.partition('=')[2]} > {value}"
    names = display_names or {}
    return f"{names.get(better.lower(), better)} > {names.get(worse.lower(), worse)}"


def judge_claims(claims: Sequence[str], finals: Mapping[str, Mapping[str, Sequence[float]]], test: str = "welch",
                 strict: bool = False, display_names: Mapping[str, str] | None = None) -> tuple[list[Verdict], list[str]]:
    """The verdicts on ``claims`` ("A>B", :func:`parse_claim`) on each panel's final values (panel -> line label ->
    one value per run), by ``test`` (a :data:`TESTS` name; a one-sample test where a side is a number), and the
    claims about lines without runs, not judged (or, with ``strict``, an error: for claims a user typed, where it
    is most likely a typo). ``display_names`` are how line labels read in a verdict (``matd3`` -> ``MATD3``)."""
    if test not in TESTS:
        raise ValueError(f"unknown test {test!r}: choose from {list(TESTS)}")
    verdicts: list[Verdict] = []
    not_judged: list[str] = []
    all_labels = {label.lower() for panel_finals in finals.values() for label in panel_finals}
    for claim in claims:
        better, worse = parse_claim(claim)
        missing = [label for label in (better, worse) if label.lower() not in all_labels and _number(label) is None]
        if missing:
            problem = f"claim {claim!r}: no line labelled {missing} (lines: {sorted(all_labels)})"
            if strict:
                raise ValueError(problem)
            not_judged.append(problem)
            continue
        for panel, panel_finals in finals.items():
            by_label = {label.lower(): values for label, values in panel_finals.items()}
            if _number(worse) is not None and better.lower() in by_label:  # "line > value"
                comparison = one_sample_test(by_label[better.lower()], _number(worse))
            elif _number(better) is not None and worse.lower() in by_label:  # "value > line": the line's side
                line_test = one_sample_test(by_label[worse.lower()], _number(better))
                comparison = Comparison(line_test.test, line_test.mean_b, line_test.mean_a, -line_test.high,
                                        -line_test.low, line_test.p_value, line_test.confidence, line_test.detectable)
            elif better.lower() in by_label and worse.lower() in by_label:
                comparison = TESTS[test](by_label[better.lower()], by_label[worse.lower()])
            else:
                continue
            verdicts.append(Verdict(_claim_text(better, worse, display_names), panel, comparison))
    return verdicts, not_judged
