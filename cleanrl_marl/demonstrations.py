"""Recorded tank games as training data: ``--demonstrations DIR`` puts them into a run's replay buffer.

Every ``.npz`` record in DIR (``python -m tank.play --record``, or the games ``pvai`` and ``aivai`` record by
default, docs/tank.md) is read with :func:`tank.recording.load_episode` and checked against the run: its task is
the run's env, its scenario workbook the run's (the same file contents), it holds every agent the run trains under
the same name with the run's observation size, and it was played without the action mask (a record keeps the
actions given, not those a mask carried out). Only the trained team's agents are read (on tank_battle red; blue's
part of a record is not mirrored into red's).

Each recorded step becomes the joint transition the run would have stored itself (:class:`VecEnv`'s conventions):
an agent out of the game has a zero observation, zero reward and ``termination=True``; an agent's last
observation (the step it was destroyed) is kept as a real one; rewards are the run's ``reward_mode`` of them; and
a record's episode ends, for the run, at the first step after which none of the trained agents is in the game,
with its real last observation as the next observation. The transitions go in through ``ReplayBuffer.add``, so
they are stored as every other row (tank images as bits). They count toward the buffer's size; the run's random
warm-up (``--learning-starts``) is played as before, and its first update samples demonstrations and warm-up alike.
"""

from __future__ import annotations

import filecmp
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from cleanrl_marl.envs import tank_task
from tank.recording import RECORD_SUFFIX, Episode, load_episode

FLAG = "--demonstrations"


class Transitions(NamedTuple):
    """Joint transitions, one row each, as ``ReplayBuffer.add`` takes them: observations and real next
    observations (N, joint_obs), actions (N, joint_action), rewards and terminations (N, n_agents), and whether
    the row's next observation is its own (an episode's last step) rather than the next row's."""

    obs: np.ndarray
    next_obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    episode_ended: np.ndarray


def record_files(folder: str | Path) -> list[Path]:
    """The ``.npz`` records in ``folder``, sorted by name; ValueError unless it is a folder holding at least one."""
    path = Path(folder)
    if not path.exists():
        raise ValueError(f"{path}: no such folder (from {Path.cwd()})")
    if not path.is_dir():
        raise ValueError(f"{path}: not a folder of recorded games (.npz files from python -m tank.play --record)")
    files = sorted(file for file in path.iterdir() if file.suffix.lower() == RECORD_SUFFIX and file.is_file())
    if not files:
        raise ValueError(f"{path}: holds no recorded game (.npz file from python -m tank.play --record)")
    return files


def run_scenario(env_id: str, scenario: str | None) -> Path:
    """The scenario workbook a run on ``env_id`` plays: ``scenario`` (``--scenario``), or the task's shipped one."""
    from tank.env import shipped_scenario

    return Path(scenario) if scenario is not None else shipped_scenario(tank_task_of(env_id).scenario)


def tank_task_of(env_id: str) -> Any:
    """The tank task of ``env_id``; ValueError for an env whose games are not recorded (not tank)."""
    task = tank_task(env_id)
    if task is None:
        raise ValueError(f"env {env_id!r} has no recorded games: demonstrations are tank records (the tank ids)")
    return task


def check_fits(episode: Episode, where: Path, envs: Any, env_id: str, scenario: str | None,
               action_mask: bool) -> None:
    """ValueError, naming the file ``where``, unless ``episode`` was played in the run's game (see the module)."""
    metadata = episode.metadata
    task = tank_task_of(env_id)
    if metadata.get("task") != task.name:
        raise ValueError(f"{where}: a game of task {metadata.get('task')!r}; this run trains on {env_id!r} "
                         f"(task {task.name!r})")
    recorded, wanted = Path(str(metadata.get("scenario"))), run_scenario(env_id, scenario)
    same = recorded.is_file() and wanted.is_file() and filecmp.cmp(recorded, wanted, shallow=False)
    if not same:
        raise ValueError(f"{where}: played on scenario {str(recorded)!r}, not the run's {str(wanted)!r} "
                         "(or that file is gone or has changed)")
    if metadata.get("action_mask") or action_mask:
        raise ValueError(f"{where}: demonstrations need games and a run without the action mask (a record keeps "
                         f"the actions given, not those the mask carried out)")
    missing = [agent for agent in envs.agents if agent not in episode.agents]
    if missing:
        raise ValueError(f"{where}: has no agents {missing} of the team this run trains (it holds {episode.agents})")
    for agent, size in zip(envs.agents, envs.observation_sizes):
        recorded_size = int(np.prod(episode.observations.shape[2:]))
        if recorded_size != size:
            raise ValueError(f"{where}: agent {agent!r} observes {recorded_size} numbers; the run's observe {size}")


def episode_transitions(episode: Episode, envs: Any) -> Transitions:
    """The joint transitions of the run's agents (``envs.agents``) in ``episode``, as the run would store them."""
    columns = [episode.agent_index(agent) for agent in envs.agents]
    observed = episode.observed[:, columns]  # (T+1, n): alive, and an agent's last observation
    observations = episode.observations[:, columns].reshape(len(observed), len(columns), -1)
    joint = np.where(observed[..., None], observations, 0.0).astype(np.float32).reshape(len(observed), -1)
    acting = episode.alive[:-1, columns]  # (T, n)
    actions = np.where(acting[..., None], episode.actions[:, columns], 0.0).astype(np.float32)
    rewards = np.where(acting, episode.rewards[:, columns], 0.0).astype(np.float32)
    terminations = episode.terminations[:, columns] | ~acting  # an agent out of the game stays terminated
    gone = ~episode.alive[1:, columns].any(axis=1)  # none of the run's agents left in the game after step t
    steps = int(np.argmax(gone)) + 1 if gone.any() else episode.num_steps
    ended = np.zeros(steps, dtype=bool)
    ended[-1:] = True  # the record's (or the team's) last step; a record cut short ends here too
    return Transitions(joint[:steps], joint[1 : steps + 1], actions[:steps].reshape(steps, -1),
                       envs.training_rewards(rewards[:steps]), terminations[:steps].astype(np.float32), ended)


def read_demonstrations(folder: str | Path, envs: Any, env_id: str, scenario: str | None = None,
                        action_mask: bool = False) -> Transitions:
    """Every record in ``folder``, checked against the run (:func:`check_fits`), as one block of transitions in
    the order of the files and their steps; ValueError naming the first file that does not fit."""
    tank_task_of(env_id)
    parts = []
    for file in record_files(folder):
        episode = load_episode(file)  # EpisodeFormatError (a ValueError) names the file and the field
        check_fits(episode, file, envs, env_id, scenario, action_mask)
        parts.append(episode_transitions(episode, envs))
    return Transitions(*(np.concatenate(arrays) for arrays in zip(*parts)))


def check_room(total: int, capacity: int, num_envs: int) -> None:
    """ValueError unless ``total`` recorded transitions (at least one) fit a buffer of ``capacity`` rows taken
    ``num_envs`` at a time without writing over one another."""
    if total == 0:
        raise ValueError("the recorded games hold no step")
    if -(-total // num_envs) * num_envs > capacity:
        raise ValueError(f"{total:,} recorded transitions do not fit a replay buffer of {capacity:,} (--buffer-size)")


def add_transitions(rb: Any, transitions: Transitions) -> None:
    """Add ``transitions`` to the replay buffer ``rb`` through its ``add``, ``rb.num_envs`` rows a step (a
    :class:`~cleanrl_marl.buffers.SeedReplayBuffers`: into every seed's buffer alike).

    The rows are cut into ``num_envs`` consecutive runs, one per env copy's column of the buffer, so that a row's
    next observation is the next row of its column as in a live run; each run's last row keeps its own next
    observation. A buffer step holds ``num_envs`` rows: when their number does not divide the transitions', the
    last step's free rows take the first transitions again (fewer than ``num_envs`` rows stored twice).
    """
    total, columns = len(transitions.obs), rb.num_envs
    check_room(total, rb.capacity, columns)
    length = -(-total // columns)
    order = (np.arange(columns * length) % total).reshape(columns, length)  # column k: transitions k*length ...
    ended = transitions.episode_ended[order]
    ended[:, -1] = True
    add = getattr(rb, "add_to_every_seed", rb.add)  # a many-seed run's buffers: every seed's alike
    for step in range(length):
        rows = order[:, step]
        add(transitions.obs[rows], transitions.next_obs[rows], transitions.actions[rows],
               transitions.rewards[rows], transitions.terminations[rows], episode_ended=ended[:, step])


def add_demonstrations(rb: Any, envs: Any, args: Any) -> None:
    """The scripts' ``--demonstrations DIR``: every record in ``args.demonstrations`` into ``rb`` before the run
    starts (nothing without the flag); the recorded transitions of the team the run trains, checked against its
    env (``args.env``, ``args.scenario``, ``args.action_mask``)."""
    if args.demonstrations is None:
        return
    from cleanrl_marl.envs import env_spec

    action_mask = env_spec(args.env).applies_action_mask(args.action_mask)
    transitions = read_demonstrations(args.demonstrations, envs, args.env, args.scenario, action_mask)
    add_transitions(rb, transitions)
    print(f"{FLAG}: {len(transitions.obs):,} recorded transitions from {args.demonstrations} in the replay buffer")
