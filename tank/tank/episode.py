"""The episode runner behind the play tool: one episode of a TankEnv, each agent driven by a
Controller, optionally drawn in a window and recorded (see tank.recording)."""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .controllers import Controller
from .env import TankEnv
from .recording import (
    Episode, EpisodeRecorder, SavedRecord, check_record_target, keep_episode, partial_record_path,
)
from .scenario import TEAM_NAMES

if TYPE_CHECKING:  # the window loads pygame: only a windowed episode needs it
    from .window import PlayWindow


@dataclass
class EpisodeResult:
    """What :func:`run_episode` returns."""

    steps: int
    returns: dict[str, float]  # each agent's summed reward
    team_scores: tuple[float, float]  # game.scores: red, blue
    winner: str | None  # "red", "blue", "draw", or None (no decision: scoring, or quit early)
    completed: bool  # False when the player quit before the episode ended
    episode: Episode | None  # the record, when run_episode(record=True)
    reason: str | None = None  # why it ended (env.outcome()["reason"]); None when quit early
    saved: SavedRecord | None = None  # where the record was saved, with run_episode(record_to=...)


def run_episode(
    env: TankEnv,
    controllers: Mapping[str, Controller],
    *,
    seed: int | None = None,
    window: PlayWindow | None = None,
    record: bool = False,
    record_state: bool = False,
    metadata: Mapping[str, Any] | None = None,
    record_to: str | os.PathLike[str] | None = None,
) -> EpisodeResult:
    """Play one episode of ``env``, each agent driven by ``controllers[agent]``.

    ``controllers`` must cover ``env.possible_agents``: keyboard players, bots, or any
    policy (`PolicyController`). With ``window`` the episode is drawn and the player may
    pause or quit; without it, it runs as fast as it can. With ``record`` the returned
    result carries the whole episode (``record_state`` adds ``env.state()``), with
    ``metadata`` stored alongside; every step is checked as it is recorded.

    ``record_to`` (a ``.npz`` path; implies ``record``) is checked before the episode starts
    (`tank.recording.check_record_target`) and the record is saved there at its end, before the
    window shows the outcome (`tank.recording.keep_episode`; ``result.saved`` says where). If
    the episode stops on an exception (a controller's error, a value the recorder refuses,
    Ctrl-C), the steps played are saved beside it (`tank.recording.partial_record_path`, with
    the exception in metadata ``aborted_by``) and the exception carries a note saying where.
    """
    target = None if record_to is None else check_record_target(record_to)
    missing = [agent for agent in env.possible_agents if agent not in controllers]
    if missing:
        raise ValueError(f"run_episode: no controller for agents {missing}")
    for agent in env.possible_agents:
        if not isinstance(controllers[agent], Controller):
            kind = type(controllers[agent]).__name__
            raise ValueError(f"run_episode: the controller of {agent!r} is a {kind}, not a Controller "
                             f"(an object with act(agent, observation, game))")
    observations, _ = env.reset(seed=seed)
    game = env.game
    recorder = None
    if record or target is not None:
        teams = {tank.agent: TEAM_NAMES[tank.team] for tank in game.tanks}
        space = env.observation_space(env.possible_agents[0])
        recorder = EpisodeRecorder(env.possible_agents, [teams[a] for a in env.possible_agents], metadata,
                                   observation_bounds=(space.low, space.high),
                                   state_bounds=(env.state_space.low, env.state_space.high))
        recorder.reset(observations, state=env.state() if record_state else None)
    returns = dict.fromkeys(env.possible_agents, 0.0)
    completed = True
    try:
        while env.agents:
            if window is not None:
                window.before_step(game)
                if window.quit:
                    completed = False
                    break
            actions = {agent: controllers[agent].act(agent, observations[agent], game) for agent in env.agents}
            observations, rewards, terminations, truncations, _ = env.step(actions)
            for agent, reward in rewards.items():
                returns[agent] += reward
            if recorder is not None:
                state = env.state() if record_state else None
                recorder.step(actions, observations, rewards, terminations, truncations, state=state)
            if window is not None:
                window.draw(game)
        episode = saved = None
        if recorder is not None:
            _write_outcome(env, recorder, completed=completed)
            episode = recorder.episode()
            if target is not None:
                saved = keep_episode(target, episode)
    except BaseException as error:
        if recorder is not None and target is not None:
            _add_note(error, _keep_unfinished(env, recorder, target, error))
        raise
    outcome = env.outcome()
    if window is not None and completed:
        window.show_outcome(game, outcome)
    return EpisodeResult(game.step_count, returns, (game.scores[0], game.scores[1]), outcome["winner"], completed,
                         episode, outcome["reason"], saved)


def _add_note(error: BaseException, note: str) -> None:
    """``error.add_note(note)``; Python 3.10 has no add_note, but the ``__notes__`` it reads."""
    if hasattr(error, "add_note"):
        error.add_note(note)
    else:
        error.__notes__ = [*getattr(error, "__notes__", ()), note]


def _write_outcome(env: TankEnv, recorder: EpisodeRecorder, *, completed: bool, **fields: Any) -> None:
    """The record's account of how the episode went, into its metadata: no outcome unless it ended,
    and the team scores only when the record holds every step that made them."""
    outcome = env.outcome() if completed else {"winner": None, "reason": None}
    if recorder.num_steps == env.game.step_count:
        fields["team_scores"] = [float(score) for score in env.game.scores]
    recorder.update_metadata(steps=recorder.num_steps, completed=completed, winner=outcome["winner"],
                             reason=outcome["reason"], **fields)


def _keep_unfinished(env: TankEnv, recorder: EpisodeRecorder, target: os.PathLike[str], error: BaseException) -> str:
    """Save the steps recorded before ``error`` stopped the episode beside ``target``; say where."""
    if recorder.num_steps == 0:
        return "no step was played: nothing recorded"
    message = str(error).splitlines()[0] if str(error) else ""
    aborted_by = f"{type(error).__name__}: {message}" if message else type(error).__name__
    try:
        # the recorder refused or never got the failing step: the record ends at the last step it holds
        _write_outcome(env, recorder, completed=not recorder.in_game(), aborted_by=aborted_by)
        saved = keep_episode(partial_record_path(target), recorder.episode())
    except Exception as failure:  # the game's own error is the one to raise; say why nothing was kept
        return f"the {recorder.num_steps} steps played could not be saved ({type(failure).__name__}: {failure})"
    played = f"the {recorder.num_steps} steps played before it"
    return f"{played} are saved in {saved.path}" if saved.problem is None else f"{played}: {saved.problem}"
