"""Episode records: exact round trip, padding of agents that left, every value checked at the step it is
recorded, every field of a file checked against the others, record targets checked before a game."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest

from tank.recording import (
    EpisodeFormatError, EpisodeRecorder, RecordingError, RecordTargetError, check_record_target, keep_episode,
    load_episode, partial_record_path, save_episode,
)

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
    with pytest.raises(RecordingError, match="step 0: unknown agent 'green_0'"):
        recorder.step({"green_0": np.zeros(3)}, obs, {}, no, no)
    with pytest.raises(RecordingError, match=r"step 0: actions\['red_0'\] has shape \(2,\), expected \(3,\)"):
        recorder.step({"red_0": np.zeros(2)}, obs, {}, no, no)
    with pytest.raises(RecordingError, match=r"step 0: observations\['red_1'\] has shape \(5,\), expected \(4,\)"):
        recorder.step({}, {**obs, "red_1": np.zeros(5, np.float32)}, {}, no, no)
    with pytest.raises(RecordingError, match="2 teams"):
        EpisodeRecorder(AGENTS, TEAMS[:2])
    assert recorder.num_steps == 0


def test_agent_that_left_cannot_act():
    recorder = EpisodeRecorder(["a"], ["red"])
    recorder.reset({"a": np.zeros(OBS_SHAPE, np.float32)})
    recorder.step({"a": np.zeros(3)}, {"a": np.zeros(OBS_SHAPE, np.float32)}, {"a": 0.0}, {"a": True}, {"a": False})
    with pytest.raises(ValueError, match="already left"):
        recorder.step({"a": np.zeros(3)}, {}, {}, {}, {})


# ---------------------------------------------------------------------- every value at its own step
def _step(live: list[str] = AGENTS) -> dict[str, dict]:
    """One step's dicts, all in the spaces: every live agent stands still, gets 0, goes on."""
    return {
        "actions": {a: np.array([0.0, 0.0, -1.0], np.float32) for a in live},
        "observations": {a: np.zeros(OBS_SHAPE, np.float32) for a in live},
        "rewards": dict.fromkeys(live, 0.0),
        "terminations": dict.fromkeys(live, False),
        "truncations": dict.fromkeys(live, False),
    }


def _started(**bounds) -> EpisodeRecorder:
    recorder = EpisodeRecorder(AGENTS, TEAMS, observation_bounds=(-1.0, 1.0), **bounds)
    recorder.reset(_step()["observations"])
    recorder.step(**_step())
    return recorder


@pytest.mark.parametrize(
    ("field", "agent", "value", "message"),
    [
        ("actions", "red_1", [0.0, 2.0, 0.0], r"actions\['red_1'\] holds 2 at element 1, outside its space \[-1, 1\]"),
        ("actions", "red_1", [0.0, np.nan, 0.0], r"actions\['red_1'\] holds nan at element 1, not a finite number"),
        ("actions", "red_1", "up", r"actions\['red_1'\] must be real numbers, got str of dtype <U2"),
        ("actions", "red_1", [True, False, True], r"actions\['red_1'\] must be real numbers, got list of dtype bool"),
        ("actions", "red_1", None, r"actions\['red_1'\] must be real numbers, got NoneType of dtype object"),
        ("actions", "red_1", np.zeros((1, 3)), r"actions\['red_1'\] has shape \(1, 3\), expected \(3,\)"),
        ("observations", "blue_0", [0.0, 0.0, 1.05, 0.0],
         r"observations\['blue_0'\] holds 1.05 at element 2, outside its space \[-1, 1\]"),
        ("observations", "blue_0", [0.0, 0.0, np.inf, 0.0],
         r"observations\['blue_0'\] holds inf at element 2, not a finite"),
        ("observations", "blue_0", np.zeros(OBS_SHAPE, np.complex64), r"observations\['blue_0'\] must be real numbers"),
        ("observations", "blue_0", [[0.0, 1.0], [0.0]], r"observations\['blue_0'\] cannot be read as numbers"),
        ("rewards", "red_0", "1.0", r"rewards\['red_0'\] must be real numbers, got str"),
        ("rewards", "red_0", [1.0, 2.0], r"rewards\['red_0'\] must be one number, got shape \(2,\)"),
        ("rewards", "red_0", 1e39, r"rewards\['red_0'\] holds inf, not a finite number"),  # beyond float32
        ("terminations", "red_0", "False", r"terminations\['red_0'\] is 'False' \(str\), not a bool"),
        ("truncations", "blue_0", 0, r"truncations\['blue_0'\] is 0 \(int\), not a bool"),
    ],
)
def test_a_bad_value_is_refused_at_its_step_and_what_was_recorded_still_saves(field, agent, value, message, tmp_path):
    recorder = _started()
    bad = _step()
    bad[field] = {**bad[field], agent: value}
    with pytest.raises(RecordingError, match=r"^EpisodeRecorder step 1: " + message):
        recorder.step(**bad)
    assert recorder.num_steps == 1  # nothing of the refused step was recorded
    recorder.step(**_step())
    episode = load_episode(save_episode(tmp_path / "ep.npz", recorder.episode()))
    assert episode.num_steps == 2 and (episode.actions[:, :, 2] == -1.0).all()


@pytest.mark.parametrize("field", ["actions", "observations", "rewards", "terminations", "truncations"])
def test_every_agent_in_the_game_is_accounted_for_at_each_step(field):
    recorder = _started()
    step = _step()
    del step[field]["red_1"]
    with pytest.raises(RecordingError, match=rf"step 1: {field} has no entry for agents \['red_1'\], which are in"):
        recorder.step(**step)
    step = _step()
    step[field] = list(step[field].values())
    with pytest.raises(RecordingError, match=rf"step 1: {field} must be a dict agent -> value, got list"):
        recorder.step(**step)


def test_an_agent_that_left_gets_nothing_more():
    recorder = _started()
    step = _step()
    step["terminations"]["red_1"] = True
    recorder.step(**step)
    for field in ("observations", "rewards", "terminations"):
        step = _step([a for a in AGENTS if a != "red_1"])
        step[field]["red_1"] = _step()[field]["red_1"]
        with pytest.raises(RecordingError, match=rf"step 2: {field}\['red_1'\] given, but agent 'red_1' had already"):
            recorder.step(**step)


def test_bounds_per_element_are_checked_per_element():
    """A space whose bounds differ between elements (the stall reading grows beyond 1) is checked
    element by element; the record's metadata keeps the overall [low, high]."""
    low, high = np.full(OBS_SHAPE, -1.0), np.array([1.0, 1.0, 5.0, 1.0])
    recorder = EpisodeRecorder(AGENTS, TEAMS, observation_bounds=(low, high))
    assert recorder.metadata["observation_bounds"] == [-1.0, 5.0]
    recorder.reset(_step()["observations"])
    step = _step()
    step["observations"]["red_0"] = np.array([0.0, 0.0, 3.0, 0.0], np.float32)
    recorder.step(**step)
    step["observations"]["red_0"] = np.array([0.0, 3.0, 0.0, 0.0], np.float32)
    with pytest.raises(RecordingError, match=r"\['red_0'\] holds 3 at element 1, outside its space \[-1, 1\]"):
        recorder.step(**step)
    step["observations"]["red_0"] = np.array([0.0, 0.0, 5.5, 0.0], np.float32)
    with pytest.raises(RecordingError, match=r"holds 5.5 at element 2, outside its space \[-1, 5\]"):
        recorder.step(**step)
    with pytest.raises(RecordingError, match=r"observation_bounds of shape \(3,\) do not fit observations of shape"):
        EpisodeRecorder(AGENTS, TEAMS, observation_bounds=(np.zeros(3), np.ones(3))).reset(_step()["observations"])


def test_states_are_checked_at_each_step():
    recorder = EpisodeRecorder(AGENTS, TEAMS, state_bounds=(-1.0, 1.0))
    recorder.reset(_step()["observations"], state=np.zeros((2, 3), np.float32))
    with pytest.raises(RecordingError, match=r"step 0: state has shape \(3,\), expected \(2, 3\)"):
        recorder.step(**_step(), state=np.zeros(3, np.float32))
    with pytest.raises(RecordingError, match=r"step 0: state holds -2 at element \(1, 0\), outside its space"):
        recorder.step(**_step(), state=np.array([[0, 0, 0], [-2, 0, 0]], np.float32))
    with pytest.raises(RecordingError, match="step 0: a state was recorded before but not now"):
        recorder.step(**_step())
    with pytest.raises(RecordingError, match="step 0: state must be real numbers, got ndarray of dtype bool"):
        recorder.step(**_step(), state=np.zeros((2, 3), bool))
    recorder.step(**_step(), state=np.ones((2, 3), np.float32))
    assert recorder.episode().states.shape == (2, 2, 3)


def test_metadata_and_names_that_cannot_be_saved_are_refused_where_given(tmp_path):
    with pytest.raises(RecordingError, match="metadata field 'scenario' cannot be stored as JSON"):
        EpisodeRecorder(AGENTS, TEAMS, {"scenario": tmp_path / "x.xlsx"})
    with pytest.raises(RecordingError, match="metadata field 'agents' is the recorder's own"):
        EpisodeRecorder(AGENTS, TEAMS, {"agents": AGENTS})
    with pytest.raises(RecordingError, match=r"'agents' is \['red_0', 7\], expected a list of agent names"):
        EpisodeRecorder(["red_0", 7], TEAMS[:2])
    with pytest.raises(RecordingError, match=r"'agents' is \[\], expected a list of agent names"):
        EpisodeRecorder([], [])
    with pytest.raises(RecordingError, match="metadata field 'teams' puts agent 'blue_0' in team 'red'"):
        EpisodeRecorder(AGENTS, ["red", "red", "red"])
    with pytest.raises(RecordingError, match="metadata field 'seed' is 'seven', expected a whole number or null"):
        EpisodeRecorder(AGENTS, TEAMS, {"seed": "seven"})
    recorder = _started()
    with pytest.raises(RecordingError, match="metadata field 'team_scores' cannot be stored as JSON"):
        recorder.update_metadata(team_scores=[np.float32(1.0)])
    with pytest.raises(RecordingError, match="reset: observations must be a dict"):
        EpisodeRecorder(AGENTS, TEAMS).reset([np.zeros(OBS_SHAPE)])


# ---------------------------------------------------------------------- fields checked against each other
def _finished() -> EpisodeRecorder:
    recorder = _record_three_steps()
    recorder.update_metadata(steps=3, completed=True, winner="draw", reason="time_up", team_scores=[1.0, 2.0],
                             controllers=dict.fromkeys(AGENTS, "bot:easy"))
    return recorder


def _set(name, index, value):
    def spoil(episode):
        getattr(episode, name)[index] = value
    return spoil


def _meta(**fields):
    return lambda episode: episode.metadata.update(fields)


def _keep_red_0_in_the_game(episode):
    """red_0 is not truncated at the last step: it is still in the game at the end."""
    episode.truncations[2, 0] = False
    episode.alive[3, 0] = True


def _retype(name, dtype):
    return lambda episode: setattr(episode, name, getattr(episode, name).astype(dtype))


CONTRADICTIONS = [
    (_meta(steps=4), "metadata field 'steps' says 4 but the arrays hold 3 steps"),
    (_meta(steps="3"), "metadata field 'steps' is '3', expected a number of steps"),
    (_meta(teams=["red", "blue", "blue"]), "metadata field 'teams' puts agent 'red_1' in team 'blue'"),
    (_meta(teams=["red", "red", "green"]), r"metadata field 'teams' is .*expected a list of team names"),
    (_meta(teams=["red", "red"]), "metadata lists 3 agents but 2 teams"),
    (lambda e: e.metadata.pop("controllers") and e.metadata.update(agents=AGENTS[:2], teams=TEAMS[:2]),
     r"array 'observations' has shape \(4, 3, 4\), expected \(4, 2\)"),
    (_meta(winner="green"), "metadata field 'winner' is 'green'"),
    (_meta(completed="yes"), "metadata field 'completed' is 'yes', expected true or false"),
    (_meta(controllers={"red_0": "bot:easy"}), "metadata field 'controllers' is .*expected a name for each agent"),
    (_meta(observation_bounds=[1.0, -1.0]),
     r"metadata field 'observation_bounds' is \[1.0, -1.0\], expected \[low, high\]"),
    (_set("terminations", (0, 0), True),
     "arrays 'terminations'/'truncations' end agent 'red_0' at step 0, but array 'alive' keeps it in the game at "
     "time 1"),
    (_set("terminations", (1, 1), False),
     "array 'alive' takes agent 'red_1' at step 1 out of the game, but neither 'terminations' nor 'truncations'"),
    (_set("truncations", (2, 1), True), "array 'truncations' ends agent 'red_1' at step 2, which was not in the game"),
    (_set("observed", (1, 0), False), "array 'observed' has no observation of agent 'red_0' at time 1, when it is in"),
    (_set("observed", (3, 1), True), "array 'observed' marks an observation of agent 'red_1' at time 3, after the"),
    (_set("actions", (2, 1, 0), 0.5), "array 'actions' holds data for agent 'red_1' at step 2, when it is not in"),
    (_set("rewards", (2, 1), 0.0), "array 'rewards' holds data for agent 'red_1' at step 2"),
    (_set("observations", (3, 1, 0), 0.0), "array 'observations' holds data for agent 'red_1' at time 3"),
    (_keep_red_0_in_the_game, r"metadata field 'completed' is true but agents \['red_0'\] are still in the game"),
    (lambda e: _keep_red_0_in_the_game(e) or e.metadata.update(completed=False),
     r"metadata fields \{'winner': 'draw', 'reason': 'time_up'\} name an outcome, but field 'completed' says"),
    (_meta(completed=False), "metadata field 'completed' is false but every agent has left the game"),
    (_retype("actions", np.float64), "array 'actions' has dtype float64, expected float32"),
    (_retype("alive", np.int8), "array 'alive' has dtype int8, expected bool"),
    (_retype("observations", np.complex64), "array 'observations' has dtype complex64, expected numbers"),
]


@pytest.mark.parametrize(("spoil", "message"), CONTRADICTIONS)
def test_fields_that_contradict_each_other_are_refused_naming_the_file_and_the_field(spoil, message, tmp_path):
    episode = _finished().episode()
    load_episode(save_episode(tmp_path / "good.npz", episode))  # the record itself is consistent
    spoil(episode)
    path = tmp_path / "spoilt.npz"
    np.savez(path, metadata=np.array(json.dumps(episode.metadata)), **episode.arrays())
    with pytest.raises(EpisodeFormatError, match=message) as error:
        load_episode(path)
    assert str(error.value).startswith(f"{path}: ")
    with pytest.raises(EpisodeFormatError, match=message):
        save_episode(tmp_path / "not_written.npz", episode)
    assert not (tmp_path / "not_written.npz").exists()


def test_metadata_that_is_no_json_string_is_refused(tmp_path):
    episode = _finished().episode()
    path = tmp_path / "numbers.npz"
    np.savez(path, metadata=np.arange(3), **episode.arrays())
    with pytest.raises(EpisodeFormatError, match=r"numbers.npz: array 'metadata' is int64 of shape \(3,\), not one"):
        load_episode(path)


# ---------------------------------------------------------------------- targets and where a record is kept
def test_a_record_target_is_a_writable_npz_file_name(tmp_path):
    assert check_record_target(tmp_path / "new.npz") == tmp_path / "new.npz"
    assert not list(tmp_path.iterdir()), "the check leaves nothing behind"
    existing = save_episode(tmp_path / "old.npz", _finished().episode())
    assert check_record_target(str(existing)) == existing  # a record is replaced
    (tmp_path / "sub").mkdir()
    (tmp_path / "file.txt").write_text("x")
    cases = [
        (tmp_path / "sub", "is a directory; name a file in it, e.g. "),
        (tmp_path / "gone" / "x.npz", "folder .*gone does not exist"),
        (tmp_path / "file.txt" / "x.npz", r"file.txt is a file, not a folder"),
        (tmp_path / "x.txt", r"its file name ends in \.npz \(e\.g\. x\.txt\.npz\)"),
        ("", "an empty file name"),
        (3, "a record target is a file name, not a int"),
    ]
    if hasattr(os, "mkfifo"):
        os.mkfifo(tmp_path / "pipe.npz")
        cases.append((tmp_path / "pipe.npz", "exists and is not a regular file"))
    for target, reason in cases:
        with pytest.raises(RecordTargetError, match=reason) as error:
            check_record_target(target)
        assert str(error.value).startswith(repr(target) if not target else str(target))


def test_a_folder_that_takes_no_files_is_refused(tmp_path, monkeypatch):
    real_open = os.open

    def read_only(path, flags, *args):
        if str(path).startswith(str(tmp_path)) and flags & os.O_CREAT:
            raise PermissionError(13, "Permission denied")
        return real_open(path, flags, *args)

    monkeypatch.setattr(os, "open", read_only)
    with pytest.raises(RecordTargetError, match=rf"x.npz: cannot write in folder {tmp_path} \(Permission denied\)"):
        check_record_target(tmp_path / "x.npz")


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root writes in read-only folders")
def test_a_read_only_folder_is_refused(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        with pytest.raises(RecordTargetError, match="cannot write in folder"):
            check_record_target(folder / "x.npz")
    finally:
        folder.chmod(0o755)


def test_a_record_that_cannot_be_written_where_asked_is_kept_in_the_temporary_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    (tmp_path / "file.txt").write_text("x")
    episode = _finished().episode()
    asked = tmp_path / "file.txt" / "x.npz"  # its folder is a file: not writable, whatever the user's rights
    saved = keep_episode(asked, episode)
    assert saved.path.parent == tmp_path / "tmp" and saved.path.suffix == ".npz"
    assert saved.problem.startswith(f"cannot write {asked} (")
    assert saved.problem.endswith(f"the record is saved in {saved.path} instead")
    np.testing.assert_array_equal(load_episode(saved.path).actions, episode.actions)
    assert keep_episode(tmp_path / "ok.npz", episode) == (tmp_path / "ok.npz", None)


def test_the_partial_record_lies_beside_the_target():
    assert partial_record_path("runs/game.npz") == Path("runs/game.partial.npz")
    assert partial_record_path("game.NPZ") == Path("game.partial.NPZ")
