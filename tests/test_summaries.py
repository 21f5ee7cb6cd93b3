"""The runs' CSV summaries (cleanrl_marl/summaries.py) of synthetic event files: binning, keys, metadata, order, CLI."""

import numpy as np
import pytest
from torch.utils.tensorboard import SummaryWriter

from cleanrl_marl import plots
from cleanrl_marl.summaries import load_summaries, parse_summary, summarize_events

NUM_ENVS = 4
STEPS = np.arange(1, 41) * 100 - 4  # episodes end every 100 env steps, like 25-step episodes on 4 copies


def write_events(folder, env, algorithm, seed, values, steps=STEPS, key="charts/episodic_return", **extra):
    """An event folder as a script writes it: the hyperparameters table and one scalar per step."""
    writer = SummaryWriter(str(folder))
    arguments = {"exp_name": algorithm, "env": env, "seed": seed, "num_envs": NUM_ENVS, "eval_episodes": 10, **extra}
    writer.add_text("hyperparameters", "|param|value|\n|-|-|\n" + "\n".join(f"|{k}|{v}|" for k, v in arguments.items()))
    for step, value in zip(steps, values):
        writer.add_scalar(key, float(value), int(step))
    writer.close()


def write_summary(tmp_path, summaries, env, algorithm, seed, values, grid="", **kwargs):
    events = tmp_path / "events" / f"{env}_{algorithm}_{seed}_{grid}"
    write_events(events, env, algorithm, seed, values, **kwargs)
    name = f"{env}__{algorithm}__{seed}" + (f"__{grid}" if grid else "")
    (summaries / f"{name}.csv").write_text(summarize_events(events, {"grid": grid}, bin_steps=1000))


def test_summarize_records_the_logged_grid_arguments_and_names_files_as_the_runner(tmp_path):
    for beta in (0.1, 10.0):
        write_events(tmp_path / "events" / f"b{beta}", "simple_spread", "mastd3", 3, np.zeros(len(STEPS)),
                     beta=beta, num_candidates=50)
    plots.main(["summarize", *map(str, sorted((tmp_path / "events").iterdir())), "--experiment", "sweep",
                "--summaries", str(tmp_path / "summaries"), "--grid", "beta", "num-candidates"])
    folder = tmp_path / "summaries" / "sweep"
    assert sorted(p.name for p in folder.iterdir()) == ["simple_spread__mastd3__3__beta=0.1__num-candidates=50.csv",
                                                        "simple_spread__mastd3__3__beta=10.0__num-candidates=50.csv"]
    summaries = load_summaries(folder)
    assert sorted(s.field("beta") for s in summaries) == ["0.1", "10.0"]
    assert {s.field("num-candidates") for s in summaries} == {"50"}
    with pytest.raises(ValueError, match="logged no argument 'alpha'"):
        summarize_events(tmp_path / "events" / "b0.1", grid_names=["alpha"])


def test_summaries_load_in_seed_order(tmp_path):
    summaries = tmp_path / "summaries"
    summaries.mkdir()
    for seed in (10, 2, 1, 9):
        write_summary(tmp_path, summaries, "simple_spread", "matd3", seed, np.full(len(STEPS), float(seed)))
    assert [s.field("seed") for s in load_summaries(summaries)] == ["1", "2", "9", "10"]


def test_summary_bins_keys_and_reads_back_the_run(tmp_path):
    events = tmp_path / "run"
    write_events(events, "simple_spread", "matd3", 7, np.arange(len(STEPS)), reward_mode="sum")
    text = summarize_events(events, {"experiment": "x"}, bin_steps=1000)
    summary = parse_summary(text)
    assert summary.field("algorithm") == "matd3" and summary.field("seed") == "7"
    assert summary.field("num_envs") == str(NUM_ENVS) and summary.field("experiment") == "x"
    curve = summary.curve("charts/episodic_return")
    # bin k holds steps 1000k .. 1000k + 999: the logged values 10k .. 10k + 9, of NUM_ENVS episodes each
    np.testing.assert_array_equal(curve.steps, [996, 1996, 2996, 3996])
    np.testing.assert_allclose(curve.values, [4.5, 14.5, 24.5, 34.5])
    np.testing.assert_array_equal(curve.counts, [10 * NUM_ENVS] * 4)


def test_summary_keeps_only_the_selected_keys(tmp_path):
    events = tmp_path / "run"
    write_events(events, "simple_spread", "matd3", 1, np.zeros(len(STEPS)), key="losses/actor_loss")
    writer = SummaryWriter(str(events))
    writer.add_scalar("qbias/estimate/agent_0", 1.5, 10)
    writer.add_scalar("eval/episodic_return", 3.0, 100)
    writer.close()
    summary = parse_summary(summarize_events(events))
    assert list(summary.curves) == ["eval/episodic_return", "qbias/estimate/agent_0"]
    assert summary.curve("eval/episodic_return").counts.tolist() == [10]  # eval_episodes episodes per point
    assert summary.curve("qbias/estimate/agent_0").counts.tolist() == [1]  # not episodes: one logged point
    with pytest.raises(ValueError, match="no key 'charts/episodic_return'"):
        summary.curve("charts/episodic_return")
