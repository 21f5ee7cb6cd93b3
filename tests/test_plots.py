"""The plot tool on synthetic event files with known means: final values, CI bands and verdicts of figures, CLI.
The statistics themselves: tests/test_run_statistics.py."""

import math

import numpy as np
import pytest

pytest.importorskip("matplotlib")
from torch.utils.tensorboard import SummaryWriter  # noqa: E402

from cleanrl_marl import plots  # noqa: E402
from cleanrl_marl.summaries import Curve, RunSummary, load_summaries, read_summary, summarize_events  # noqa: E402
from tests.test_summaries import STEPS, write_events, write_summary  # noqa: E402

T_975_DOF2 = 4.302652729911275  # the 97.5% quantile of Student's t with 2 degrees of freedom
@pytest.fixture
def fig6_summaries(tmp_path):
    """Three seeds per algorithm; seed s adds (s - 2) to a known base curve, so the spread over seeds is 1."""
    summaries = tmp_path / "summaries"
    summaries.mkdir()
    base = {"maddpg": -60.0, "matd3": -50.0, "m2atd3": -40.0}
    for algorithm, level in base.items():
        for seed in (1, 2, 3):
            write_summary(tmp_path, summaries, "simple_spread", algorithm, seed,
                          level + np.linspace(0, 10, len(STEPS)) + (seed - 2))
    return summaries


def test_final_value_averages_the_last_episodes_weighting_a_partial_bin():
    curve = Curve(np.arange(1, 6) * 1000, np.array([1.0, 2, 3, 4, 5]), np.full(5, 200))
    summary = RunSummary({}, {"k": curve})
    assert plots.final_value(summary, "k", 400) == pytest.approx(4.5)
    assert plots.final_value(summary, "k", 300) == pytest.approx((5 * 200 + 4 * 100) / 300)
    assert plots.final_value(summary, "k", 10_000) == pytest.approx(3.0)  # fewer episodes than asked: all of them


def test_mean_band_has_the_known_mean_and_t_interval(fig6_summaries):
    spec = plots.FIGURES["fig6"]
    result = plots.evaluate_figure(load_summaries(fig6_summaries), spec)
    band = result.bands["simple_spread"]["MATD3"]
    expected_mean = np.array([read_summary(fig6_summaries / "simple_spread__matd3__2.csv")
                              .curve("charts/episodic_return").values]).ravel()
    np.testing.assert_allclose(band.mean, expected_mean, rtol=1e-5)
    # the seeds differ by -1, 0, +1: standard deviation 1, half-width t * 1 / sqrt(3)
    np.testing.assert_allclose(band.high - band.mean, T_975_DOF2 / math.sqrt(3), rtol=1e-4)
    np.testing.assert_allclose(band.mean - band.low, T_975_DOF2 / math.sqrt(3), rtol=1e-4)
    assert band.runs == 3
    assert list(result.bands["simple_spread"]) == ["MADDPG", "MATD3", "M2ATD3"]


def test_figure_cli_draws_png_and_svg_and_prints_verdicts(fig6_summaries, tmp_path, capsys):
    out = tmp_path / "figures"
    plots.main(["fig6", "--summaries", str(fig6_summaries), "--out", str(out), "--final-episodes", "40",
                "--floor", "simple_spread=-75"])
    printed = capsys.readouterr().out
    assert (out / "fig6.png").read_bytes().startswith(b"\x89PNG")
    svg = (out / "fig6.svg").read_text()
    assert "env steps" in svg and "episodic team return" in svg and "M2ATD3 (n=3)" in svg and "random policy" in svg
    # m2atd3 ends 10 above matd3 with a spread of 1 over seeds; the last 40 episodes are the last bin
    assert "M2ATD3 > MATD3 on simple_spread: held (Welch's t, p = " in printed
    assert "MATD3 > MADDPG on simple_spread: held" in printed
    assert "not judged: claim 'mastd3>matd3': no line labelled ['mastd3']" in printed  # no runs of it
    table_row = next(line for line in printed.splitlines() if line.startswith("| simple_spread | MATD3 |"))
    last_bin_mean = -50.0 + np.linspace(0, 10, len(STEPS))[-10:].mean()
    assert f"{last_bin_mean:.2f} +- {T_975_DOF2 / math.sqrt(3):.2f}" in table_row
    assert (out / "fig6.md").read_text() in printed


def test_fig7_lines_are_grid_values_and_claims_name_them(tmp_path, capsys):
    summaries = tmp_path / "summaries"
    summaries.mkdir()
    for alpha, level in (("0.2", -50.0), ("0.5", -40.0), ("0.8", -40.2)):
        for seed in (1, 2, 3):
            write_summary(tmp_path, summaries, "simple_spread", "m2atd3", seed,
                          np.full(len(STEPS), level + 0.5 * (seed - 2)), grid=f"alpha={alpha}")
    plots.main(["fig7", "--summaries", str(summaries), "--out", str(tmp_path / "out"), "--test", "bootstrap",
                "--name", "fig7_0.3"])
    printed = capsys.readouterr().out
    assert "alpha 0.5 > 0.2 on simple_spread: held (bootstrap" in printed
    assert "alpha 0.5 > 0.8 on simple_spread: not separable at this budget" in printed
    assert "alpha=0.8 (n=3)" in (tmp_path / "out" / "fig7_0.3.svg").read_text()
    assert (tmp_path / "out" / "fig7_0.3.png").exists() and (tmp_path / "out" / "fig7_0.3.md").exists()


def test_default_runs_from_another_folder_join_a_sweep_line(tmp_path, capsys):
    # Fig. 7 from a sweep of alpha 0.2 and 0.8 plus Fig. 6's default M2ATD3 runs (alpha 0.5, the default)
    sweep, default_runs = tmp_path / "fig7", tmp_path / "fig6"
    sweep.mkdir()
    default_runs.mkdir()
    for seed in (1, 2, 3):
        for alpha, level in (("0.2", -50.0), ("0.8", -45.0)):
            write_summary(tmp_path, sweep, "simple_spread", "m2atd3", seed,
                          np.full(len(STEPS), level + 0.5 * (seed - 2)), grid=f"alpha={alpha}")
        for algorithm in ("m2atd3", "matd3"):
            write_summary(tmp_path, default_runs, "simple_spread", algorithm, seed,
                          np.full(len(STEPS), -40.0 + 0.5 * (seed - 2)))
    summaries = load_summaries([sweep, default_runs], {"algorithm": ["m2atd3"]}, {"alpha": "0.5"})
    assert sorted(s.field("alpha") for s in summaries) == ["0.2"] * 3 + ["0.5"] * 3 + ["0.8"] * 3
    plots.main(["fig7", "--summaries", str(sweep), str(default_runs), "--only", "algorithm=m2atd3",
                "--defaults", "alpha=0.5", "--out", str(tmp_path / "out")])
    printed = capsys.readouterr().out
    assert "alpha 0.5 > 0.2 on simple_spread: held" in printed and "alpha 0.5 > 0.8 on simple_spread: held" in printed
    assert "| simple_spread | alpha=0.5 | 3 | -40.00 +- " in printed  # the default runs, and not MATD3's
    with pytest.raises(SystemExit, match="bad --defaults 'alpha'"):
        plots.main(["fig7", "--summaries", str(sweep), "--defaults", "alpha"])


def test_exclude_drops_one_experiments_runs_of_one_algorithm(tmp_path, capsys):
    # Fig. 12's shape: M2ATD3 in two experiments (an older setting and today's), MATD3 in the first only
    for experiment, algorithms in (("old", ("matd3", "m2atd3")), ("today", ("m2atd3",))):
        folder = tmp_path / experiment
        folder.mkdir()
        for algorithm in algorithms:
            for seed in (1, 2, 3):
                level = {"matd3": -40.0, "m2atd3": -50.0 if experiment == "old" else -30.0}[algorithm]
                events = tmp_path / "events" / f"{experiment}_{algorithm}_{seed}"
                write_events(events, "simple_spread", algorithm, seed, np.full(len(STEPS), level + seed))
                (folder / f"simple_spread__{algorithm}__{seed}.csv").write_text(
                    summarize_events(events, {"experiment": experiment, "grid": ""}, bin_steps=1000))
    folders = [tmp_path / "old", tmp_path / "today"]
    kept = load_summaries(folders, exclude=[{"experiment": "old", "algorithm": "m2atd3"}])
    assert sorted((s.field("experiment"), s.field("algorithm")) for s in kept) == \
        [("old", "matd3")] * 3 + [("today", "m2atd3")] * 3
    assert len(load_summaries(folders, exclude=[{"experiment": "old"}])) == 3  # one field: that experiment
    plots.main(["fig6", "--summaries", *map(str, folders), "--exclude", "experiment=old,algorithm=m2atd3",
                "--claims", "m2atd3>matd3", "--out", str(tmp_path / "out")])
    printed = capsys.readouterr().out
    assert "| simple_spread | M2ATD3 | 3 | -28.00 +- " in printed  # today's runs alone, not the old -48
    assert "M2ATD3 > MATD3 on simple_spread: held" in printed
    with pytest.raises(SystemExit, match="bad --exclude 'algorithm'"):
        plots.main(["fig6", "--summaries", *map(str, folders), "--exclude", "experiment=old,algorithm"])
    with pytest.raises(SystemExit, match="matches .* and none of"):
        plots.main(["fig6", "--summaries", str(tmp_path / "today"), "--exclude", "algorithm=m2atd3"])


def test_bad_claims_and_filters_are_named(fig6_summaries, tmp_path):
    summaries = load_summaries(fig6_summaries)
    spec = plots.FigureSpec("t", ("charts/episodic_return",), "y", ("env",), ("algorithm",), claims=("ddpg>matd3",))
    with pytest.raises(ValueError, match=r"claim 'ddpg>matd3': no line labelled \['ddpg'\]"):
        plots.evaluate_figure(summaries, spec, strict_claims=True)
    assert plots.evaluate_figure(summaries, spec).not_judged == [
        "claim 'ddpg>matd3': no line labelled ['ddpg'] (lines: ['m2atd3', 'maddpg', 'matd3'])"]
    with pytest.raises(SystemExit, match="no line labelled"):
        plots.main(["fig6", "--summaries", str(fig6_summaries), "--out", str(tmp_path), "--claims", "matd3>ddpg"])
    with pytest.raises(ValueError, match="unknown test 'ttest'"):
        plots.evaluate_figure(summaries, plots.FIGURES["fig6"], test="ttest")
    with pytest.raises(SystemExit, match="no summary in .* matches"):
        plots.main(["fig6", "--summaries", str(fig6_summaries), "--only", "env=tank_battle"])
    with pytest.raises(SystemExit, match="bad --floor 'simple_spread'"):
        plots.main(["fig6", "--summaries", str(fig6_summaries), "--floor", "simple_spread"])
    with pytest.raises(SystemExit, match="usage"):
        plots.main(["fig99"])


def test_fig5_draws_estimate_and_true_value_per_algorithm(tmp_path, capsys):
    summaries = tmp_path / "summaries"
    summaries.mkdir()
    for algorithm, bias in (("matd3", -2.0), ("m2atd3", 0.5)):
        for seed in (1, 2):
            events = tmp_path / "events" / f"{algorithm}{seed}"
            write_events(events, "simple_spread", algorithm, seed, np.full(5, -10.0 + bias + seed),
                         steps=np.arange(1, 6) * 5000, key="qbias/estimate")
            writer = SummaryWriter(str(events))
            for step in np.arange(1, 6) * 5000:
                writer.add_scalar("qbias/true_value", -10.0 + seed, int(step))
            writer.close()
            (summaries / f"{algorithm}{seed}.csv").write_text(summarize_events(events, bin_steps=5000))
    result = plots.evaluate_figure(load_summaries(summaries), plots.FIGURES["fig5"])
    assert set(result.bands) == {"MATD3", "M2ATD3"}
    matd3 = result.bands["MATD3"]
    np.testing.assert_allclose(matd3["estimate"].mean - matd3["true value"].mean, -2.0, rtol=1e-5)
    plots.main(["fig5", "--summaries", str(summaries), "--out", str(tmp_path / "out")])
    assert (tmp_path / "out" / "fig5.svg").exists() and not (tmp_path / "out" / "fig5.md").exists()


def test_fig5_bias_judges_the_sign_of_each_bias_and_the_differences(tmp_path, capsys):
    """Bias -2 (seeds -2.5, -2, -1.5) for MATD3 below 0, +3 for MADDPG above it, M2ATD3's -0.1 not separable from 0."""
    summaries = tmp_path / "summaries"
    summaries.mkdir()
    steps = np.arange(1, 8) * 100_000
    for algorithm, bias in (("maddpg", 3.0), ("matd3", -2.0), ("m2atd3", -0.1)):
        for seed in (1, 2, 3):
            # the last 5 checkpoints hold the bias; the first two are far off and must not count
            values = np.r_[50.0, 50.0, np.full(5, bias + (seed - 2) / 2)]
            write_summary(tmp_path, summaries, "simple_spread", algorithm, seed, values, steps=steps, key="qbias/bias")
    spec = plots.FIGURES["fig5_bias"]
    result = plots.evaluate_figure(load_summaries(summaries), spec)
    finals = result.finals["simple_spread"]
    np.testing.assert_allclose(finals["MATD3"], [-2.5, -2.0, -1.5])
    verdicts = {v.claim: v.comparison for v in result.verdicts}
    assert verdicts["MADDPG > 0"].verdict == "held" and verdicts["0 > MATD3"].verdict == "held"
    assert verdicts["0 > M2ATD3"].verdict == "not separable at this budget"
    assert verdicts["M2ATD3 > MATD3"].verdict == "held"
    # the one-sample interval: mean 2 (for 0 - MATD3) +- t(0.975, 2) * 0.5 / sqrt(3)
    half = T_975_DOF2 * 0.5 / math.sqrt(3)
    assert verdicts["0 > MATD3"].low == pytest.approx(2.0 - half) and verdicts["0 > MATD3"].high == pytest.approx(2.0 + half)
    assert verdicts["0 > MATD3"].mean_a == 0.0 and verdicts["0 > MATD3"].mean_b == pytest.approx(-2.0)
    assert any("mastd3" in problem.lower() for problem in result.not_judged)  # no MASTD3 runs: listed, not judged
    plots.main(["fig5_bias", "--summaries", str(summaries), "--out", str(tmp_path / "out")])
    report = (tmp_path / "out" / "fig5_bias.md").read_text()
    assert "over the last 5 checkpoints" in report and "0 > MATD3 on simple_spread: held (one-sample t" in report


def test_fig5_true_compares_the_last_true_values_with_maddpgs(tmp_path):
    """True values -20 +- 1 (MADDPG), -15 (MATD3) and -20.2 (M2ATD3) over the last 5 checkpoints, after a far-off start."""
    summaries = tmp_path / "summaries"
    summaries.mkdir()
    steps = np.arange(1, 8) * 100_000
    for algorithm, level in (("maddpg", -20.0), ("matd3", -15.0), ("m2atd3", -20.2)):
        for seed in (1, 2, 3):
            values = np.r_[-60.0, -60.0, np.full(5, level + (seed - 2))]
            write_summary(tmp_path, summaries, "simple_spread", algorithm, seed, values, steps=steps,
                          key="qbias/true_value")
    result = plots.evaluate_figure(load_summaries(summaries), plots.FIGURES["fig5_true"])
    np.testing.assert_allclose(result.finals["simple_spread"]["MATD3"], [-16.0, -15.0, -14.0])
    verdicts = {v.claim: v.comparison.verdict for v in result.verdicts}
    assert verdicts == {"MATD3 > MADDPG": "held", "M2ATD3 > MADDPG": "not separable at this budget"}
    assert any("mastd3" in problem.lower() for problem in result.not_judged)


def test_the_battle_figure_draws_the_win_rate_against_each_bot(tmp_path):
    summaries = tmp_path / "summaries"
    summaries.mkdir()
    steps = np.arange(1, 6) * 5000
    for seed, (easy, hard) in enumerate(((0.9, 0.2), (1.0, 0.6)), start=1):
        events = tmp_path / "events" / str(seed)
        write_events(events, "tank_battle", "matd3", seed, np.full(5, easy), steps=steps, key="eval/bot_easy/win_rate")
        writer = SummaryWriter(str(events))
        for step in steps:
            writer.add_scalar("eval/bot_hard/win_rate", hard, int(step))
        writer.close()
        (summaries / f"run{seed}.csv").write_text(summarize_events(events, bin_steps=5000))
    result = plots.evaluate_figure(load_summaries(summaries), plots.FIGURES["battle"])
    bands = result.bands["tank_battle"]
    np.testing.assert_allclose(bands["MATD3 bot easy/win rate"].mean, 0.95, rtol=1e-6)
    np.testing.assert_allclose(bands["MATD3 bot hard/win rate"].mean, 0.4, rtol=1e-6)
    easy = bands["MATD3 bot easy/win rate"]  # a t-interval over 2 runs: 0.95 +- 0.64, cut to the rates' 0 to 1
    assert np.all(easy.high == 1.0) and np.all(easy.low > 0.3) and np.all(bands["MATD3 bot hard/win rate"].low == 0.0)
    plots.main(["battle", "--summaries", str(summaries), "--out", str(tmp_path / "out")])
    assert (tmp_path / "out" / "battle.png").exists()
    # against the hard bot alone: each run's final value is its mean over its last 10 evaluations (here all 5)
    hard = plots.evaluate_figure(load_summaries(summaries), plots.FIGURES["battle_hard"])
    np.testing.assert_allclose(sorted(hard.finals["tank_battle"]["MATD3"]), [0.2, 0.6], rtol=1e-6)
    assert "over the last 10 evaluations" in plots.markdown_report(hard, plots.FIGURES["battle_hard"])


def test_the_hard_bot_s_final_win_rate_is_the_mean_of_the_last_ten_evaluations(tmp_path):
    events = tmp_path / "events"
    rates = np.r_[np.zeros(5), np.linspace(0.1, 1.0, 10)]  # 15 evaluations; the last 10 average 0.55
    write_events(events, "tank_battle", "matd3", 1, rates, steps=np.arange(1, 16) * 5000, key="eval/bot_hard/win_rate")
    summaries = tmp_path / "summaries"
    summaries.mkdir()
    (summaries / "run.csv").write_text(summarize_events(events, bin_steps=5000))
    hard = plots.evaluate_figure(load_summaries(summaries), plots.FIGURES["battle_hard"])
    np.testing.assert_allclose(hard.finals["tank_battle"]["MATD3"], [0.55], rtol=1e-6)
