"""``--demonstrations DIR``: recorded tank games in the replay buffer, row for row as recorded; a record that
does not fit the run refused in one line; a script run that starts from them."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from cleanrl_marl.buffers import ReplayBuffer
from cleanrl_marl.demonstrations import add_transitions, read_demonstrations
from cleanrl_marl.envs import make_env
from tank.env import shipped_scenario
from tank.play import main as tank_play
from tank.recording import load_episode, save_episode
from tests.test_cli import refused
from tests.test_scripts import TANK_RUN, run_script

# (task, seed) -> a short headless game of bots; on battle, hard-bot seeds 2 and 3 lose red tanks mid-game
# (seed 2: all three, the game ends when the last goes; seed 3: one, red wins), scoring's run the full 30 steps
GAMES = {"battle": [2, 3], "scoring": [0]}


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """task -> a folder of recorded games of that task."""
    folders = {}
    for task, seeds in GAMES.items():
        folder = tmp_path_factory.mktemp(task)
        for seed in seeds:
            assert tank_play(["--task", task, "--mode", "bvb", "--headless", "--difficulty", "hard", "--seed",
                              str(seed), "--max-steps", "40", "--record", str(folder / f"seed{seed}.npz")]) == 0
        folders[task] = folder
    return folders


class AllRows:
    """A stand-in for the sampling generator: `ReplayBuffer.sample` then gives every stored row, in order."""

    def integers(self, low, high, size):
        return np.arange(high)


def stored(rb):
    """Every row of ``rb`` as flat arrays: (obs, next_obs, actions, rewards, terminations), rewards and
    terminations (rows, n_agents)."""
    obs, next_obs, actions, rewards, terminations = rb.sample(rb.size, AllRows())
    return (obs.joint_rows().numpy(), next_obs.joint_rows().numpy(), actions.numpy(), rewards.T.numpy(),
            terminations.T.numpy())


def expected_rows(folder, envs):
    """What the buffer must hold, written from the records' arrays: the trained team's columns, a slot without
    data (an agent out of the game, NaN in the record) zero, an agent out of the game terminated, and each game
    cut at the first step after which the team has no tank left."""
    rows = {name: [] for name in ("obs", "next_obs", "actions", "rewards", "terminations")}
    for file in sorted(folder.glob("*.npz")):
        episode = load_episode(file)
        columns = [episode.agents.index(agent) for agent in envs.agents]
        alive = episode.alive[:, columns]
        team_gone = np.flatnonzero(~alive[1:].any(axis=1))
        steps = team_gone[0] + 1 if len(team_gone) else episode.num_steps
        observations = np.nan_to_num(episode.observations[:, columns], nan=0.0).reshape(len(alive), -1)
        rows["obs"].append(observations[:steps])
        rows["next_obs"].append(observations[1 : steps + 1])
        rows["actions"].append(np.nan_to_num(episode.actions[:steps, columns], nan=0.0).reshape(steps, -1))
        rows["rewards"].append(envs.training_rewards(np.nan_to_num(episode.rewards[:steps, columns], nan=0.0)))
        rows["terminations"].append(episode.terminations[:steps, columns] | ~alive[:steps])
    return {name: np.concatenate(parts) for name, parts in rows.items()}


@pytest.mark.parametrize("env_id, task", [("tank_battle", "battle"), ("tank_scoring", "scoring")])
def test_the_buffer_holds_the_recorded_transitions_row_by_row(recordings, env_id, task):
    envs = make_env(env_id, 1)
    rb = ReplayBuffer.for_envs(1000, envs, "cpu")
    add_transitions(rb, read_demonstrations(recordings[task], envs, env_id))
    expected = expected_rows(recordings[task], envs)
    assert rb.size == len(expected["obs"])
    for name, held in zip(expected, stored(rb)):
        np.testing.assert_array_equal(held, expected[name], err_msg=name)  # stored exactly: bits and float32 copies
    envs.close()


def test_a_tank_destroyed_mid_game_looks_as_the_env_layer_reports_it(recordings):
    """battle seed 2: red_0 is in the game for 21 steps; its last observation (the step it is destroyed) is a
    real one, then zeros, zero reward and terminated, as `VecEnv` reports a tank that is gone."""
    envs = make_env("tank_battle", 1)
    rb = ReplayBuffer.for_envs(1000, envs, "cpu")
    add_transitions(rb, read_demonstrations(recordings["battle"], envs, "tank_battle"))
    obs, next_obs, _, rewards, terminations = stored(rb)
    size = envs.observation_sizes[0]
    episode = load_episode(recordings["battle"] / "seed2.npz")
    last = int(episode.alive[:, 0].sum()) - 1  # red_0's last step in the game
    assert terminations[last, 0] == 1.0 and terminations[: last, 0].max() == 0.0
    assert np.abs(next_obs[last, :size]).sum() > 0  # its real last observation
    assert not next_obs[last + 1, :size].any() and not obs[last + 2, :size].any()
    assert (terminations[last + 1 : episode.num_steps, 0] == 1.0).all()
    assert len(obs) > episode.num_steps  # seed 3's game follows: seed 2's ended with the last red tank
    envs.close()


def test_with_several_env_copies_every_transition_is_stored_and_next_observations_stay_right(recordings):
    """7 copies (60 transitions): the transitions in 7 consecutive runs, one per buffer column; the free rows of
    the last buffer step take the first transitions again; every sampled next observation is its transition's."""
    copies = 7
    envs = make_env("tank_battle", copies)
    transitions = read_demonstrations(recordings["battle"], envs, "tank_battle")
    rb = ReplayBuffer.for_envs(1000, envs, "cpu")
    add_transitions(rb, transitions)
    total = len(transitions.obs)
    length = -(-total // copies)
    assert total % copies != 0 and rb.size == copies * length  # the case with repeated rows
    obs, next_obs, *_ = stored(rb)
    for row in range(rb.size):
        index = ((row % copies) * length + row // copies) % total
        np.testing.assert_array_equal(obs[row], transitions.obs[index])
        np.testing.assert_array_equal(next_obs[row], transitions.next_obs[index])
    envs.close()


def write_record(folder, episode, name="game.npz"):
    folder.mkdir(exist_ok=True)
    save_episode(folder / name, episode)
    return folder


def one_line(err, *fragments):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --demonstrations: "), err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


def test_records_that_do_not_fit_the_run_are_refused_in_one_line(recordings, tmp_path, capsys):
    battle = load_episode(recordings["battle"] / "seed3.npz")
    base = ["--env", "tank_battle", "--demonstrations"]
    one_line(refused("matd3", [*base, str(recordings["scoring"])], capsys), "seed0.npz", "task 'scoring'")
    other_map = dataclasses.replace(battle, metadata={**battle.metadata,
                                                      "scenario": str(shipped_scenario("scoring.xlsx"))})
    folder = write_record(tmp_path / "map", other_map)
    one_line(refused("matd3", [*base, str(folder)], capsys), "game.npz", "scoring.xlsx")
    blue = dataclasses.replace(battle, metadata={**battle.metadata, "agents": battle.agents[3:],
                                                 "teams": battle.teams[3:],
                                                 "controllers": {a: "bot:hard" for a in battle.agents[3:]}},
                               **{name: array[:, 3:] for name, array in battle.arrays().items() if name != "states"})
    folder = write_record(tmp_path / "blue", blue)
    one_line(refused("matd3", [*base, str(folder)], capsys), "game.npz", "['red_0', 'red_1', 'red_2']")
    masked = dataclasses.replace(battle, metadata={**battle.metadata, "action_mask": True})
    folder = write_record(tmp_path / "masked", masked)
    one_line(refused("matd3", [*base, str(folder)], capsys), "game.npz", "action mask")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "a.npz").write_bytes(b"not an archive")
    one_line(refused("matd3", [*base, str(broken)], capsys), "a.npz", "not a readable tank episode record")
    (tmp_path / "empty").mkdir()
    one_line(refused("matd3", [*base, str(tmp_path / "empty")], capsys), "holds no recorded game")
    one_line(refused("matd3", [*base, str(tmp_path / "missing")], capsys), "missing: no such folder")
    one_line(refused("matd3", [*base, str(broken / "a.npz")], capsys), "a.npz: not a folder of recorded games")
    one_line(refused("matd3", ["--env", "simple_spread", "--demonstrations", str(recordings["battle"])], capsys),
             "tank")
    one_line(refused("matd3", [*base, str(recordings["battle"]), "--buffer-size", "40"], capsys),
             "do not fit a replay buffer", "--buffer-size")


def test_a_record_s_metadata_is_what_the_checks_read(recordings):
    """The fields the checks read are the ones tank.play writes (a rename there would make every record refused)."""
    metadata = load_episode(recordings["battle"] / "seed2.npz").metadata
    assert metadata["task"] == "battle" and metadata["action_mask"] is False
    assert json.dumps(metadata["scenario"]).endswith('battle.xlsx"')


def test_a_script_run_starts_from_recorded_games(recordings, tmp_path):
    _, stdout = run_script("matd3", "tank_battle", tmp_path, *TANK_RUN,
                           "--demonstrations", str(recordings["battle"]))
    total = sum(load_episode(f).num_steps for f in recordings["battle"].glob("*.npz"))
    assert f"--demonstrations: {total:,} recorded transitions from {recordings['battle']}" in stdout
