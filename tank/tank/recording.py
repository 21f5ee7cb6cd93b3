"""Episode records: everything an episode produced, per step and per agent, in one file.

A record is a compressed NumPy archive (``.npz``, loaded without pickle) holding
fixed-shape arrays, one row per agent in the fixed order ``metadata["agents"]``:

    observations  (T+1, N, *obs_shape)  obs dtype; index 0 from reset, index t+1 from step t
    actions       (T, N, 3)    float32  the action each agent took at step t
    rewards       (T, N)       float32
    terminations  (T, N)       bool
    truncations   (T, N)       bool
    alive         (T+1, N)     bool     agent was in env.agents at time t (so it acts at step t)
    observed      (T+1, N)     bool     observations[t, i] is real data (alive agents, plus the
                                        final observation of the step an agent left the game)
    states        (T+1, *state_shape)   optional: env.state() at each time
    metadata      ()           str      JSON: format, format_version, tank_version, task,
                                        scenario, seed, agents, teams, observation_bounds and
                                        state_bounds ([low, high] of the spaces), plus caller's fields

Slots with no data (an agent that has left the game) are NaN in float arrays, 0 in
integer arrays and False in the boolean ones. `load_episode(path)` reads a record back and
checks its values against the spaces (actions in [-1, 1], observations and states within their
recorded bounds, data finite, an agent that left never back).
"""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

FORMAT_NAME = "tank-episode"
FORMAT_VERSION = 1
ACTION_SIZE = 3
STEP_ARRAYS = ("actions", "rewards", "terminations", "truncations")
TIME_ARRAYS = ("observations", "alive", "observed")
REQUIRED_METADATA = ("format", "format_version", "agents", "teams")


class EpisodeFormatError(ValueError):
    """A file is not a readable tank episode record."""


def tank_version() -> str:
    """The installed tank package's version, or "unknown" when run from a source tree."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("tank")
    except PackageNotFoundError:
        return "unknown"


def _blank(shape: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
    """An array meaning "no data": NaN for floats, 0 for integers, False for booleans."""
    if np.issubdtype(dtype, np.floating):
        return np.full(shape, np.nan, dtype=dtype)
    return np.zeros(shape, dtype=dtype)


@dataclass
class Episode:
    """One recorded episode; see the module docstring for every array's shape and meaning."""

    metadata: dict[str, Any]
    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    alive: np.ndarray
    observed: np.ndarray
    states: np.ndarray | None = None

    @property
    def agents(self) -> list[str]:
        """Agent names, in the order of the N axis."""
        return list(self.metadata["agents"])

    @property
    def teams(self) -> list[str]:
        """Team name of each agent, in the order of the N axis."""
        return list(self.metadata["teams"])

    @property
    def num_steps(self) -> int:
        """T, the number of env steps recorded."""
        return int(self.actions.shape[0])

    def agent_index(self, agent: str) -> int:
        """Position of ``agent`` on the N axis."""
        try:
            return self.agents.index(agent)
        except ValueError:
            raise KeyError(f"agent {agent!r} is not in this episode; agents are {self.agents}") from None

    def returns(self) -> dict[str, float]:
        """Sum of each agent's rewards over the steps it took part in."""
        totals = np.nansum(self.rewards, axis=0)
        return {agent: float(totals[i]) for i, agent in enumerate(self.agents)}

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays by name, as stored in the file (without metadata)."""
        named = {name: getattr(self, name) for name in (*TIME_ARRAYS, *STEP_ARRAYS)}
        if self.states is not None:
            named["states"] = self.states
        return named

    def validate(self, where: str = "episode") -> None:
        """Raise EpisodeFormatError if the arrays and metadata do not fit together."""
        for key in REQUIRED_METADATA:
            if key not in self.metadata:
                raise EpisodeFormatError(f"{where}: metadata has no {key!r} field")
        n = len(self.metadata["agents"])
        if len(self.metadata["teams"]) != n:
            raise EpisodeFormatError(f"{where}: metadata lists {n} agents but {len(self.metadata['teams'])} teams")
        t = self.actions.shape[0] if self.actions.ndim else -1
        expected = {
            "observations": (t + 1, n),
            "alive": (t + 1, n),
            "observed": (t + 1, n),
            "actions": (t, n, ACTION_SIZE),
            "rewards": (t, n),
            "terminations": (t, n),
            "truncations": (t, n),
        }
        for name, prefix in expected.items():
            shape = getattr(self, name).shape
            if shape[: len(prefix)] != prefix or (name != "observations" and shape != prefix):
                wanted = f"{prefix} + obs_shape" if name == "observations" else f"{prefix}"
                raise EpisodeFormatError(f"{where}: array {name!r} has shape {shape}, expected {wanted}")
        for name in ("alive", "observed", "terminations", "truncations"):
            dtype = getattr(self, name).dtype
            if dtype != np.bool_:
                raise EpisodeFormatError(f"{where}: array {name!r} has dtype {dtype}, expected bool")
        if self.states is not None and self.states.shape[:1] != (t + 1,):
            raise EpisodeFormatError(f"{where}: array 'states' has shape {self.states.shape}, expected ({t + 1}, ...)")
        agents, teams = self.metadata["agents"], self.metadata["teams"]
        if not all(isinstance(x, str) for x in [*agents, *teams]) or len(set(agents)) != n:
            raise EpisodeFormatError(f"{where}: metadata agents and teams must be distinct names, got {agents}, {teams}")
        self._validate_values(where)

    def _validate_values(self, where: str) -> None:
        """The values against the spaces they come from: actions in the action space [-1, 1] and
        observations (and states) in the observation space [-1, 1] where there is data, finite
        rewards where an agent acted, and an agent that left never back."""
        for name in ("observations", "actions", "rewards", *(("states",) if self.states is not None else ())):
            dtype = getattr(self, name).dtype
            if dtype.kind not in "fiu":
                raise EpisodeFormatError(f"{where}: array {name!r} has dtype {dtype}, expected numbers")
        acted = self.alive[:-1]
        if (self.alive[1:] & ~self.alive[:-1]).any():
            raise EpisodeFormatError(f"{where}: array 'alive': an agent that left the game is back in it")
        observation_bounds = self.metadata.get("observation_bounds")  # written by run_episode
        state_bounds = self.metadata.get("state_bounds")
        checks = (
            ("actions", self.actions[acted], (-1.0, 1.0)),  # the tank action space
            ("observations", self.observations[self.observed], observation_bounds),
            ("rewards", self.rewards[acted], None),
            ("states", self.states, state_bounds),
        )
        for name, values, bounds in checks:
            if values is None:
                continue
            values = np.asarray(values, dtype=np.float64)
            if not np.isfinite(values).all():
                raise EpisodeFormatError(f"{where}: array {name!r} holds NaN or infinity where it holds data")
            if bounds is not None and values.size and not (bounds[0] <= values.min() and values.max() <= bounds[1]):
                raise EpisodeFormatError(
                    f"{where}: array {name!r} holds values from {values.min():g} to {values.max():g}, outside its "
                    f"space [{bounds[0]:g}, {bounds[1]:g}]"
                )


class EpisodeRecorder:
    """Accumulates an episode step by step from the env's dicts, then gives an `Episode`.

    ``agents`` fixes the order of the N axis and ``teams`` the team name of each; extra
    ``metadata`` (task, scenario, seed, ...) is stored with the record.
    """

    def __init__(self, agents: Sequence[str], teams: Sequence[str], metadata: Mapping[str, Any] | None = None) -> None:
        if len(agents) != len(teams):
            raise ValueError(f"EpisodeRecorder: {len(agents)} agents but {len(teams)} teams")
        if len(set(agents)) != len(agents):
            raise ValueError(f"EpisodeRecorder: agent names repeat: {list(agents)}")
        self.agents = list(agents)
        self.teams = list(teams)
        self._index = {agent: i for i, agent in enumerate(self.agents)}
        self.metadata = {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "tank_version": tank_version(),
            **dict(metadata or {}),
            "agents": self.agents,
            "teams": self.teams,
        }
        self._obs_template: np.ndarray | None = None
        self._observations: list[np.ndarray] = []
        self._observed: list[np.ndarray] = []
        self._alive: list[np.ndarray] = []
        self._states: list[np.ndarray] = []
        self._steps: dict[str, list[np.ndarray]] = {name: [] for name in STEP_ARRAYS}

    @property
    def num_steps(self) -> int:
        """Steps recorded so far."""
        return len(self._steps["actions"])

    def reset(self, observations: Mapping[str, np.ndarray], state: np.ndarray | None = None) -> None:
        """Start the episode with the observations returned by ``env.reset()``."""
        if self._observations:
            raise RuntimeError("EpisodeRecorder.reset: the episode has already started; make a new recorder")
        first = np.asarray(next(iter(observations.values())))
        self._obs_template = _blank(first.shape, first.dtype)
        self._append_observations(observations, "reset")
        self._alive.append(self._mask(observations.keys(), "reset"))
        self._append_state(state)

    def step(
        self,
        actions: Mapping[str, np.ndarray],
        observations: Mapping[str, np.ndarray],
        rewards: Mapping[str, float],
        terminations: Mapping[str, bool],
        truncations: Mapping[str, bool],
        state: np.ndarray | None = None,
    ) -> None:
        """Record one ``env.step(actions)`` and what it returned."""
        if not self._observations:
            raise RuntimeError("EpisodeRecorder.step called before reset")
        where = f"step {self.num_steps}"
        alive_before = self._alive[-1]
        for agent in actions:
            if not alive_before[self._agent_slot(agent, where)]:
                raise ValueError(f"EpisodeRecorder {where}: agent {agent!r} acted but had already left the game")
        action_rows = _blank((len(self.agents), ACTION_SIZE), np.dtype(np.float32))
        for agent, action in actions.items():
            action = np.asarray(action, dtype=np.float32)
            if action.shape != (ACTION_SIZE,):
                raise ValueError(
                    f"EpisodeRecorder {where}: action of {agent!r} has shape {action.shape}, expected ({ACTION_SIZE},)"
                )
            action_rows[self._index[agent]] = action
        reward_row = _blank((len(self.agents),), np.dtype(np.float32))
        for agent, reward in rewards.items():
            reward_row[self._agent_slot(agent, where)] = reward
        self._steps["actions"].append(action_rows)
        self._steps["rewards"].append(reward_row)
        self._steps["terminations"].append(self._mask((a for a, done in terminations.items() if done), where))
        self._steps["truncations"].append(self._mask((a for a, done in truncations.items() if done), where))
        self._append_observations(observations, where)
        # PettingZoo: an agent that terminates or truncates leaves env.agents for good.
        leaving = self._steps["terminations"][-1] | self._steps["truncations"][-1]
        self._alive.append(alive_before & ~leaving)
        self._append_state(state)

    def episode(self) -> Episode:
        """The episode recorded so far, as arrays."""
        if not self._observations:
            raise RuntimeError("EpisodeRecorder.episode called before reset")
        n = len(self.agents)
        no_steps = {
            "actions": np.zeros((0, n, ACTION_SIZE), dtype=np.float32),
            "rewards": np.zeros((0, n), dtype=np.float32),
            "terminations": np.zeros((0, n), dtype=np.bool_),
            "truncations": np.zeros((0, n), dtype=np.bool_),
        }
        steps = {name: np.stack(rows) if rows else no_steps[name] for name, rows in self._steps.items()}
        episode = Episode(
            metadata=json.loads(json.dumps(self.metadata)),
            observations=np.stack(self._observations),
            alive=np.stack(self._alive),
            observed=np.stack(self._observed),
            states=np.stack(self._states) if self._states else None,
            **steps,
        )
        episode.validate("EpisodeRecorder")
        return episode

    def _agent_slot(self, agent: str, where: str) -> int:
        try:
            return self._index[agent]
        except KeyError:
            known = self.agents
            raise ValueError(f"EpisodeRecorder {where}: unknown agent {agent!r}; recorded agents are {known}") from None

    def _mask(self, agents: Any, where: str) -> np.ndarray:
        mask = np.zeros(len(self.agents), dtype=np.bool_)
        for agent in agents:
            mask[self._agent_slot(agent, where)] = True
        return mask

    def _append_observations(self, observations: Mapping[str, np.ndarray], where: str) -> None:
        assert self._obs_template is not None
        rows = np.stack([self._obs_template] * len(self.agents))
        for agent, obs in observations.items():
            obs = np.asarray(obs)
            if obs.shape != self._obs_template.shape:
                expected = self._obs_template.shape
                raise ValueError(
                    f"EpisodeRecorder {where}: observation of {agent!r} has shape {obs.shape}, expected {expected}"
                )
            rows[self._agent_slot(agent, where)] = obs
        self._observations.append(rows)
        self._observed.append(self._mask(observations.keys(), where))

    def _append_state(self, state: np.ndarray | None) -> None:
        if state is None:
            if self._states:
                raise ValueError(f"EpisodeRecorder step {self.num_steps}: a state was recorded before but not now")
            return
        if len(self._states) != len(self._observations) - 1:
            raise ValueError(
                f"EpisodeRecorder step {self.num_steps}: states must be given at reset and at every step, or never"
            )
        self._states.append(np.array(state, copy=True))


def save_episode(path: str | os.PathLike[str], episode: Episode) -> Path:
    """Write ``episode`` to ``path`` as a compressed .npz; the file appears whole or not at all."""
    path = Path(path)
    episode.validate(str(path))
    arrays = episode.arrays()
    arrays["metadata"] = np.array(json.dumps(episode.metadata))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_path = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp_path, "wb") as tmp:  # a file object: numpy adds no ".npz" to the name
            np.savez_compressed(tmp, **arrays)
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    return path


def load_episode(path: str | os.PathLike[str]) -> Episode:
    """Read a record written by `save_episode` (or ``python -m tank.play --record``)."""
    path = Path(path)
    if path.is_dir():
        raise EpisodeFormatError(f"{path}: is a directory, not an episode record (.npz file)")
    if not path.is_file():
        raise FileNotFoundError(f"episode record {path} does not exist")
    try:
        # the file is opened here, so it is closed whatever np.load makes of it (np.load leaves a
        # file it opened itself open when the archive is broken)
        with open(path, "rb") as file, np.load(file, allow_pickle=False) as archive:
            if not isinstance(archive, np.lib.npyio.NpzFile):
                raise EpisodeFormatError(f"{path}: a single .npy array, not a tank episode record (.npz)")
            contents = {name: archive[name] for name in archive.files}
    except EpisodeFormatError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as error:
        reason = f"{type(error).__name__}: {error}"
        raise EpisodeFormatError(f"{path}: not a readable tank episode record ({reason})") from error

    missing = [name for name in ("metadata", *TIME_ARRAYS, *STEP_ARRAYS) if name not in contents]
    if missing:
        raise EpisodeFormatError(f"{path}: not a tank episode record, missing arrays {missing}")
    try:
        metadata = json.loads(str(contents.pop("metadata")))
    except json.JSONDecodeError as error:
        raise EpisodeFormatError(f"{path}: metadata is not valid JSON ({error})") from error
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT_NAME:
        raise EpisodeFormatError(f"{path}: metadata does not name the format {FORMAT_NAME!r}")
    version = metadata.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise EpisodeFormatError(
            f"{path}: record format_version {version!r}; this tank package reads up to {FORMAT_VERSION}"
        )
    arrays = {name: contents[name] for name in (*TIME_ARRAYS, *STEP_ARRAYS)}
    episode = Episode(metadata=metadata, states=contents.pop("states", None), **arrays)
    episode.validate(str(path))
    return episode
