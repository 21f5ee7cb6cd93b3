"""Episode records: exact round trip, padding of agents that left, clear errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tank.recording import EpisodeFormatError, EpisodeRecorder, load_episode, save_episode

AGENTS = ["red_0", "red_1", "blue_0"]
TEAMS = ["red", "red", "blue"]
OBS_SHAPE = (4,)


def _obs(rng: np.random.Generator, agents: list[str]) -> dict[str, np.ndarray]:
    return {a: rng.standard_normal(OBS_SHAPE).astype(np.float32) for a in agents}


def _record_three_steps(with_state: bool = False) -> EpisodeRecorder:
    """red_1 is destroyed at step 1; the episode is truncated at step 2."""
    rng = np.random.default_rng(0)
    recorder = EpisodeRecorder(AGENTS, TEAMS, metadata={"task": "battle", "scenario": "x.xlsx", "seed": 7})
    state = (lambda: rng.standard_normal((2, 3)).astype(np.float32)) if with_state else (lambda: None)
    recorder.reset(_obs(rng, AGENTS), state=state())
    live = list(AGENTS)
    for step in range(3):
        actions = {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in live}
        rewards = {a: float(step + i) for i, a in enumerate(live)}
        terminations = {a: (a == "red_1" and step == 1) for a in live}
        truncations = {a: step == 2 for a in live}
        recorder.step(actions, _obs(rng, live), rewards, terminations, truncations, state=state())
        live = [a for a in live if not (terminations[a] or truncations[a])]
    return recorder


def test_round_trip_is_exact(tmp_path):
    episode = _record_three_steps(with_state=True).episode()
    path = save_episode(tmp_path / "ep.npz", episode)
    loaded = load_episode(path)
    assert loaded.metadata == episode.metadata
    for name, array in episode.arrays().items():
        back = getattr(loaded, name)
        assert back.dtype == array.dtype and back.shape == array.shape, name
        np.testing.assert_array_equal(back, array, err_msg=name)  # NaN == NaN here
    assert loaded.metadata["agents"] == AGENTS and loaded.teams == TEAMS
    assert loaded.metadata["format"] == "tank-episode" and "tank_version" in loaded.metadata


def test_shapes_masks_and_padding():
    episode = _record_three_steps().episode()
    n = len(AGENTS)
    assert episode.num_steps == 3
    assert episode.observations.shape == (4, n, *OBS_SHAPE)
    assert episode.actions.shape == (3, n, 3) and episode.actions.dtype == np.float32
    assert episode.rewards.shape == (3, n) and episode.terminations.shape == (3, n)
    assert episode.states is None
    red_1 = episode.agent_index("red_1")
    # red_1 acts at steps 0 and 1, terminates at 1, gets its final observation, then is gone.
    np.testing.assert_array_equal(episode.alive[:, red_1], [True, True, False, False])
    np.testing.assert_array_equal(episode.observed[:, red_1], [True, True, True, False])
    assert np.isnan(episode.actions[2, red_1]).all() and np.isnan(episode.rewards[2, red_1])
    assert np.isnan(episode.observations[3, red_1]).all()
    assert episode.terminations[1, red_1] and not episode.terminations[:, episode.agent_index("red_0")].any()
    np.testing.assert_array_equal(episode.truncations[2], [True, False, True])
    assert not episode.alive[3].any()  # everybody left at the truncation
    assert episode.returns() == {"red_0": 0.0 + 1.0 + 2.0, "red_1": 1.0 + 2.0, "blue_0": 2.0 + 3.0 + 3.0}


def test_missing_file_names_the_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.npz"):
        load_episode(tmp_path / "nope.npz")


@pytest.mark.parametrize("content", [b"not an archive at all", b"PK\x03\x04truncated zip"])
def test_corrupt_file_is_a_format_error(tmp_path, content):
    path = tmp_path / "bad.npz"
    path.write_bytes(content)
    with pytest.raises(EpisodeFormatError, match="bad.npz"):
        load_episode(path)


def test_truncated_record_is_a_format_error(tmp_path):
    path = save_episode(tmp_path / "ep.npz", _record_three_steps().episode())
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(EpisodeFormatError, match="ep.npz"):
        load_episode(path)


def test_other_npz_is_rejected(tmp_path):
    path = tmp_path / "other.npz"
    np.savez(path, x=np.zeros(3))
    with pytest.raises(EpisodeFormatError, match="missing arrays"):
        load_episode(path)


def test_newer_format_version_is_rejected(tmp_path):
    episode = _record_three_steps().episode()
    arrays = episode.arrays()
    arrays["metadata"] = np.array(json.dumps({**episode.metadata, "format_version": 99}))
    path = tmp_path / "future.npz"
    np.savez(path, **arrays)
    with pytest.raises(EpisodeFormatError, match="format_version 99"):
        load_episode(path)


def test_inconsistent_shapes_are_rejected(tmp_path):
    episode = _record_three_steps().episode()
    arrays = episode.arrays()
    arrays["rewards"] = arrays["rewards"][:2]
    arrays["metadata"] = np.array(json.dumps(episode.metadata))
    path = tmp_path / "short.npz"
    np.savez(path, **arrays)
    with pytest.raises(EpisodeFormatError, match="'rewards' has shape"):
        load_episode(path)


def test_recorder_rejects_bad_input():
    recorder = EpisodeRecorder(AGENTS, TEAMS)
    with pytest.raises(RuntimeError, match="before reset"):
        recorder.step({}, {}, {}, {}, {})
    recorder.reset({a: np.zeros(OBS_SHAPE, np.float32) for a in AGENTS})
    obs = {a: np.zeros(OBS_SHAPE, np.float32) for a in AGENTS}
    no = {a: False for a in AGENTS}
    with pytest.raises(ValueError, match="unknown agent 'green_0'"):
        recorder.step({"green_0": np.zeros(3)}, obs, {}, no, no)
    with pytest.raises(ValueError, match="action of 'red_0' has shape"):
        recorder.step({"red_0": np.zeros(2)}, obs, {}, no, no)
    with pytest.raises(ValueError, match="observation of 'red_1' has shape"):
        recorder.step({}, {**obs, "red_1": np.zeros(5, np.float32)}, {}, no, no)
    with pytest.raises(ValueError, match="2 teams"):
        EpisodeRecorder(AGENTS, TEAMS[:2])


def test_agent_that_left_cannot_act():
    recorder = EpisodeRecorder(["a"], ["red"])
    recorder.reset({"a": np.zeros(OBS_SHAPE, np.float32)})
    recorder.step({"a": np.zeros(3)}, {"a": np.zeros(OBS_SHAPE, np.float32)}, {"a": 0.0}, {"a": True}, {"a": False})
    with pytest.raises(ValueError, match="already left"):
        recorder.step({"a": np.zeros(3)}, {}, {}, {}, {})
