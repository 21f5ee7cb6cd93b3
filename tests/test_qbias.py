"""The Q-bias tool: true values in closed form, exact env snapshots, and a tiny run measured end to end."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cleanrl_marl import qbias
from cleanrl_marl.envs import make_env
from cleanrl_marl.summaries import parse_summary, summarize_events

ROOT = Path(__file__).resolve().parents[1]


def test_discounted_return_of_a_constant_reward_is_the_geometric_sum():
    rewards = np.full((100, 3, 2), -2.0)
    expected = -2.0 * (1 - 0.95**100) / (1 - 0.95)
    np.testing.assert_allclose(qbias.discounted_return(rewards, 0.95), np.full((3, 2), expected), rtol=1e-12)


class FakeEnv:
    """Two copies, two agents; each agent's reward is the mean of its action; never ends."""

    def __init__(self):
        self.state, self.steps = None, 0

    def set_state(self, state):
        self.state = state

    def step(self, actions):
        self.steps += 1
        rewards = np.stack([a.mean(1) for a in actions], 1)
        done = np.zeros((2, 2), dtype=bool)
        return [np.zeros((2, 1)), np.zeros((2, 1))], rewards, done, done, {}


def test_true_value_takes_the_given_action_first_then_the_policy():
    env, gamma, horizon = FakeEnv(), 0.9, 100
    first = [np.ones((2, 1)), np.full((2, 1), -1.0)]
    policy = lambda obs: [np.full((2, 1), 0.5), np.full((2, 1), 0.25)]  # noqa: E731
    values = qbias.true_values(env, {"x": 1}, first, policy, horizon, gamma)
    tail = gamma * (1 - gamma ** (horizon - 1)) / (1 - gamma)  # sum of gamma^t for t = 1 .. horizon - 1
    np.testing.assert_allclose(values, [[1 + 0.5 * tail, -1 + 0.25 * tail]] * 2, rtol=1e-12)
    assert env.steps == horizon and env.state == {"x": 1}


@pytest.mark.parametrize("env_id", ["simple_spread", "simple_speaker_listener"])
def test_restoring_a_snapshot_reproduces_the_env_exactly(env_id):
    rng = np.random.default_rng(0)
    envs = make_env(env_id, 4)
    envs.reset(seed=1)
    for _ in range(7):
        envs.step([rng.uniform(-1, 1, (4, size)) for size in envs.action_sizes])
    snapshot = envs.get_state()
    actions = [[rng.uniform(-1, 1, (4, size)) for size in envs.action_sizes] for _ in range(10)]
    first = [envs.step(a)[:2] for a in actions]
    other = make_env(env_id, 4)
    other.reset(seed=99)  # another start: only the snapshot may make them agree
    other.set_state(snapshot)
    second = [other.step(a)[:2] for a in actions]
    for (obs_1, rewards_1), (obs_2, rewards_2) in zip(first, second):
        assert all(np.array_equal(a, b) for a, b in zip(obs_1, obs_2))
        assert np.array_equal(rewards_1, rewards_2)


def test_tiny_run_with_checkpoints_then_the_tool_logs_finite_qbias_scalars(tmp_path):
    command = [sys.executable, str(ROOT / "cleanrl_marl" / "matd3.py"), "--env", "simple_spread",
               "--total-timesteps", "600", "--learning-starts", "200", "--batch-size", "32", "--num-envs", "2",
               "--checkpoint-interval", "300", "--eval-interval", "0", "--hidden-dim", "16", "--buffer-size", "1000"]
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300, env=dict(os.environ))
    assert result.returncode == 0, result.stderr[-3000:]
    (run_dir,) = (tmp_path / "runs").iterdir()
    assert sorted(p.name for p in (run_dir / "checkpoints").iterdir()) == [
        "step_300.cleanrl_model", "step_600.cleanrl_model"]

    assert qbias.run_folders(tmp_path) == [run_dir]  # the runner's scratch layout: <folder>/runs/<run>
    results = qbias.measure_run(run_dir, num_states=20, horizon=30, log=lambda line: None)
    assert sorted(results) == [300, 600]
    for result in results.values():
        assert result.agents == ["agent_0", "agent_1", "agent_2"]
        assert np.all(np.isfinite(result.estimate)) and np.all(np.isfinite(result.true_value))
        # team reward ("sum"): every agent is trained on the same reward, so the true values agree
        np.testing.assert_allclose(result.true_value, result.true_value[0], rtol=1e-6)
        assert result.true_value[0] < 0  # simple_spread's rewards are negative distances
    summary = parse_summary(summarize_events(run_dir, bin_steps=100))
    for key in ("qbias/estimate", "qbias/true_value", "qbias/bias", "qbias/estimate/agent_1",
                "qbias/true_value/agent_2", "qbias/bias/agent_0"):
        curve = summary.curve(key)
        assert list(curve.steps) == [300, 600] and np.all(np.isfinite(curve.values))
    np.testing.assert_allclose(summary.curve("qbias/true_value").values, [results[300].true_value.mean(),
                                                                          results[600].true_value.mean()], rtol=1e-5)
    assert "charts/episodic_return" in summary.curves  # the run's own events are still read beside

    qbias.measure_run(run_dir, num_states=20, horizon=30, log=lambda line: None)  # a rerun replaces, not adds
    assert len(list(run_dir.glob("*.qbias"))) == 1


def test_measuring_a_run_without_checkpoints_says_what_to_do(tmp_path):
    with pytest.raises(FileNotFoundError, match="--checkpoint-interval"):
        qbias.run_folders(tmp_path)
