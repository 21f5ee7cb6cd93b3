"""The episode runner behind the play tool: one episode of a TankEnv, each agent driven by a
Controller, optionally drawn in a window and recorded (see tank.recording)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .controllers import Controller
from .env import TankEnv
from .recording import Episode, EpisodeRecorder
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


def run_episode(
    env: TankEnv,
    controllers: Mapping[str, Controller],
    *,
    seed: int | None = None,
    window: PlayWindow | None = None,
    record: bool = False,
    record_state: bool = False,
    metadata: Mapping[str, Any] | None = None,
) -> EpisodeResult:
    """Play one episode of ``env``, each agent driven by ``controllers[agent]``.

    ``controllers`` must cover ``env.possible_agents``: keyboard players, bots, or any
    policy (`PolicyController`). With ``window`` the episode is drawn and the player may
    pause or quit; without it, it runs as fast as it can. With ``record`` the returned
    result carries the whole episode (``record_state`` adds ``env.state()``), with
    ``metadata`` stored alongside.
    """
    missing = [agent for agent in env.possible_agents if agent not in controllers]
    if missing:
        raise ValueError(f"run_episode: no controller for agents {missing}")
    observations, _ = env.reset(seed=seed)
    game = env.game
    recorder = None
    if record:
        teams = {tank.agent: TEAM_NAMES[tank.team] for tank in game.tanks}
        space = env.observation_space(env.possible_agents[0])
        bounds = {"observation_bounds": [float(space.low.min()), float(space.high.max())],
                  "state_bounds": [float(env.state_space.low.min()), float(env.state_space.high.max())]}
        recorder = EpisodeRecorder(env.possible_agents, [teams[a] for a in env.possible_agents],
                                   {**bounds, **dict(metadata or {})})
        recorder.reset(observations, state=env.state() if record_state else None)
    returns = dict.fromkeys(env.possible_agents, 0.0)
    completed = True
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
    outcome = env.outcome()
    episode = None
    if recorder is not None:
        recorder.metadata.update(steps=recorder.num_steps, completed=completed, winner=outcome["winner"],
                                 reason=outcome["reason"], team_scores=list(game.scores))
        episode = recorder.episode()
    if window is not None and completed:
        window.show_outcome(game, outcome)
    return EpisodeResult(game.step_count, returns, (game.scores[0], game.scores[1]), outcome["winner"], completed,
                         episode, outcome["reason"])
