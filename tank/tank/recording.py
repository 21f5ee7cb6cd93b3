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
integer arrays and False in the boolean ones.

Nothing recorded is lost, and nothing wrong is saved:

* `check_record_target(path)` says before a game starts whether ``path`` can take a record;
* `EpisodeRecorder` refuses, at the step it is given, any value it could not save, naming the
  step, the field and the agent, so whatever it holds can be saved;
* `keep_episode` saves a record where asked or, when that cannot be written, in the system's
  temporary folder; `partial_record_path` is where a game that stopped early keeps its steps;
* `load_episode(path)` (and `save_episode`, before it writes) checks every field against the
  format, the others and the spaces, and names the file and the field of the first that does not fit.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import zipfile
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .scenario import TEAM_NAMES

FORMAT_NAME = "tank-episode"
FORMAT_VERSION = 1
ACTION_SIZE = 3
ACTION_BOUNDS = (-1.0, 1.0)  # the tank action space
RECORD_SUFFIX = ".npz"
STEP_ARRAYS = ("actions", "rewards", "terminations", "truncations")
TIME_ARRAYS = ("observations", "alive", "observed")
FLAG_ARRAYS = ("alive", "observed", "terminations", "truncations")
REQUIRED_METADATA = ("format", "format_version", "agents", "teams")
RECORDER_METADATA = ("format", "format_version", "tank_version", "agents", "teams")  # the recorder writes these
OUTCOMES = (None, "draw", *TEAM_NAMES)  # metadata "winner"
_REAL_KINDS = "fiu"  # numpy dtype kinds of real numbers (bool, complex, text and objects are not)


class EpisodeFormatError(ValueError):
    """A file (or an `Episode`) is not a consistent tank episode record; the message names the
    file (or the place) and the field."""


class RecordingError(ValueError):
    """`EpisodeRecorder` refuses a value it could not save; the message names the step, the
    field and the agent."""


class RecordTargetError(ValueError):
    """A path that cannot take a record; the message starts with the path and says why."""


class SavedRecord(NamedTuple):
    """Where `keep_episode` saved a record."""

    path: Path
    problem: str | None = None  # why it is not where it was asked; None when it is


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


def _first(mask: np.ndarray) -> tuple[int, ...]:
    """The index of the first True of ``mask``."""
    return tuple(int(k) for k in np.argwhere(mask)[0])


def _is_whole(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_finite_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


# ---------------------------------------------------------------------------------------- Episode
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
        """Raise EpisodeFormatError, naming ``where`` and the field, unless every field fits: the
        metadata's types; the arrays' shapes and dtypes; the masks (alive, observed, terminations,
        truncations) against each other; the values against the spaces and the padding; and the
        metadata's account of the episode (steps, completed, winner, reason) against the arrays."""
        _check_metadata(self.metadata, where)
        self._check_arrays(where)
        self._check_masks(where)
        self._check_values(where)
        self._check_account(where)

    def _agent_at(self, index: tuple[int, ...], axis_name: str = "step") -> str:
        """``agent 'red_1' at step 3`` for an index (t, i, ...) of a (T or T+1, N, ...) array."""
        return f"agent {self.metadata['agents'][index[1]]!r} at {axis_name} {index[0]}"

    def _check_arrays(self, where: str) -> None:
        for name, array in self.arrays().items():
            if not isinstance(array, np.ndarray):
                raise EpisodeFormatError(f"{where}: array {name!r} is a {type(array).__name__}, not a NumPy array")
        n = len(self.metadata["agents"])
        if self.actions.ndim != 3:
            raise EpisodeFormatError(f"{where}: array 'actions' has shape {self.actions.shape}, "
                                     f"expected (T, {n}, {ACTION_SIZE})")
        t = self.actions.shape[0]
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
        if self.states is not None and (self.states.ndim < 1 or self.states.shape[0] != t + 1):
            raise EpisodeFormatError(f"{where}: array 'states' has shape {self.states.shape}, expected ({t + 1}, ...)")
        for name in FLAG_ARRAYS:
            dtype = getattr(self, name).dtype
            if dtype != np.bool_:
                raise EpisodeFormatError(f"{where}: array {name!r} has dtype {dtype}, expected bool")
        for name in ("actions", "rewards"):
            dtype = getattr(self, name).dtype
            if dtype != np.float32:
                raise EpisodeFormatError(f"{where}: array {name!r} has dtype {dtype}, expected float32")
        for name in ("observations", *(("states",) if self.states is not None else ())):
            dtype = getattr(self, name).dtype
            if dtype.kind not in _REAL_KINDS:
                raise EpisodeFormatError(f"{where}: array {name!r} has dtype {dtype}, expected numbers")

    def _check_masks(self, where: str) -> None:
        """alive, observed, terminations and truncations tell one story: an agent is in the game
        until the step that terminates or truncates it, and observed where it is in the game plus
        once more after its last step."""
        alive, observed = self.alive, self.observed
        acted = alive[:-1]
        ended = self.terminations | self.truncations
        back = alive[1:] & ~acted
        if back.any():
            t, i = _first(back)
            raise EpisodeFormatError(f"{where}: array 'alive': an agent that left the game is back in it "
                                     f"({self._agent_at((t + 1, i), 'time')})")
        for name in ("terminations", "truncations"):
            stray = getattr(self, name) & ~acted
            if stray.any():
                raise EpisodeFormatError(f"{where}: array {name!r} ends {self._agent_at(_first(stray))}, "
                                         f"which was not in the game then (array 'alive')")
        stays = ended & alive[1:]
        if stays.any():
            t, i = _first(stays)
            raise EpisodeFormatError(f"{where}: arrays 'terminations'/'truncations' end {self._agent_at((t, i))}, "
                                     f"but array 'alive' keeps it in the game at time {t + 1}")
        vanished = acted & ~ended & ~alive[1:]
        if vanished.any():
            raise EpisodeFormatError(f"{where}: array 'alive' takes {self._agent_at(_first(vanished))} out of the "
                                     f"game, but neither 'terminations' nor 'truncations' ends it there")
        unobserved = alive & ~observed
        if unobserved.any():
            raise EpisodeFormatError(f"{where}: array 'observed' has no observation of "
                                     f"{self._agent_at(_first(unobserved), 'time')}, when it is in the game")
        early = observed[:1] & ~alive[:1]
        if early.any():
            raise EpisodeFormatError(f"{where}: array 'observed' marks an observation of "
                                     f"{self._agent_at(_first(early), 'time')}, which is not in the game "
                                     f"(array 'alive')")
        late = observed[1:] & ~acted
        if late.any():
            t, i = _first(late)
            raise EpisodeFormatError(f"{where}: array 'observed' marks an observation of "
                                     f"{self._agent_at((t + 1, i), 'time')}, after the agent left the game")

    def _check_values(self, where: str) -> None:
        """The values against the spaces they come from and the padding: actions in the action
        space [-1, 1], observations (and states) within their recorded bounds, rewards finite,
        where there is data; NaN (or 0 in integer arrays) where there is none."""
        acted = self.alive[:-1]
        data_masks = {  # where each array holds data, what its first axis counts, and which mask says so
            "actions": (acted[..., None], "step", "alive"),
            "rewards": (acted, "step", "alive"),
            "observations": (self.observed.reshape(self.observed.shape + (1,) * (self.observations.ndim - 2)), "time",
                             "observed"),
        }
        for name, (mask, axis_name, mask_name) in data_masks.items():
            array = getattr(self, name)
            no_data = ~np.broadcast_to(mask, array.shape)
            padding = array[no_data]
            filled = ~np.isnan(padding) if array.dtype.kind == "f" else padding != 0
            if filled.any():
                index = tuple(axis[filled.argmax()] for axis in np.nonzero(no_data))
                blank = "NaN" if array.dtype.kind == "f" else "0"
                raise EpisodeFormatError(f"{where}: array {name!r} holds data for {self._agent_at(index, axis_name)}, "
                                         f"when it is not in the game (array {mask_name!r}; such a slot is {blank})")
        checks = {
            "actions": ACTION_BOUNDS,
            "observations": self.metadata.get("observation_bounds"),
            "rewards": None,
            "states": self.metadata.get("state_bounds"),
        }
        for name, limits in checks.items():
            array = getattr(self, name)
            if array is None:
                continue
            if name in data_masks:
                array = array[np.broadcast_to(data_masks[name][0], array.shape)]
            values = np.asarray(array, dtype=np.float64)
            if not np.isfinite(values).all():
                raise EpisodeFormatError(f"{where}: array {name!r} holds NaN or infinity where it holds data")
            if limits is not None and values.size and not (limits[0] <= values.min() and values.max() <= limits[1]):
                raise EpisodeFormatError(
                    f"{where}: array {name!r} holds values from {values.min():g} to {values.max():g}, outside its "
                    f"space [{limits[0]:g}, {limits[1]:g}]"
                )

    def _check_account(self, where: str) -> None:
        """The metadata's account of the episode (written at its end) against the arrays."""
        metadata = self.metadata
        if "steps" in metadata and metadata["steps"] != self.num_steps:
            raise EpisodeFormatError(f"{where}: metadata field 'steps' says {metadata['steps']} but the arrays hold "
                                     f"{self.num_steps} steps")
        if "completed" not in metadata:
            return
        left_in = [agent for agent, alive in zip(metadata["agents"], self.alive[-1]) if alive]
        if metadata["completed"] and left_in:
            raise EpisodeFormatError(f"{where}: metadata field 'completed' is true but agents {left_in} are still in "
                                     f"the game at the end (array 'alive')")
        if not metadata["completed"] and not left_in:
            raise EpisodeFormatError(f"{where}: metadata field 'completed' is false but every agent has left the game "
                                     f"at the end (array 'alive')")
        decided = {key: metadata.get(key) for key in ("winner", "reason") if metadata.get(key) is not None}
        if not metadata["completed"] and decided:
            raise EpisodeFormatError(f"{where}: metadata fields {decided} name an outcome, but field 'completed' "
                                     f"says the episode did not end")
        if metadata["completed"] and "reason" in metadata and metadata["reason"] is None:
            raise EpisodeFormatError(f"{where}: metadata field 'reason' is null, but field 'completed' says the "
                                     f"episode ended")


def _is_bounds(value: Any) -> bool:
    return isinstance(value, list) and len(value) == 2 and all(map(_is_finite_number, value)) and value[0] <= value[1]


# the fields that run_episode and the play tool write: what each must hold (given the agents)
_FIELD_CHECKS: dict[str, tuple[Callable[[Any, list[str]], bool], str]] = {
    "steps": (lambda value, agents: _is_whole(value) and value >= 0, "a number of steps"),
    "completed": (lambda value, agents: isinstance(value, bool), "true or false"),
    "winner": (lambda value, agents: value in OUTCOMES, f"one of {list(OUTCOMES)}"),
    "reason": (lambda value, agents: value is None or isinstance(value, str), "a reason (text) or null"),
    "seed": (lambda value, agents: value is None or _is_whole(value), "a whole number or null"),
    "team_scores": (lambda value, agents: isinstance(value, list) and all(map(_is_finite_number, value)),
                    "a list of numbers"),
    "controllers": (lambda value, agents: isinstance(value, dict) and set(value) == set(agents),
                    "a name for each agent"),
    "aborted_by": (lambda value, agents: isinstance(value, str), "text: what stopped the episode"),
    "observation_bounds": (lambda value, agents: _is_bounds(value), "[low, high]"),
    "state_bounds": (lambda value, agents: _is_bounds(value), "[low, high]"),
}


def _field_problem(key: str, value: Any, agents: list[str]) -> str | None:
    """What is wrong with metadata field ``key`` holding ``value``, or None."""
    check = _FIELD_CHECKS.get(key)
    if check is None or check[0](value, agents):
        return None
    return f"metadata field {key!r} is {value!r}, expected {check[1]}"


def _names_problem(agents: Any, teams: Any) -> str | None:
    """What is wrong with the agent and team names of a record, or None."""
    if not isinstance(agents, list) or not agents or not all(isinstance(agent, str) for agent in agents):
        return f"metadata field 'agents' is {agents!r}, expected a list of agent names"
    if len(set(agents)) != len(agents):
        return f"metadata field 'agents' is {agents!r}, expected distinct names"
    if not isinstance(teams, list) or not all(isinstance(team, str) and team in TEAM_NAMES for team in teams):
        return f"metadata field 'teams' is {teams!r}, expected a list of team names ({', '.join(TEAM_NAMES)})"
    if len(teams) != len(agents):
        return f"metadata lists {len(agents)} agents but {len(teams)} teams"
    for agent, team in zip(agents, teams):
        prefix, _, number = agent.rpartition("_")
        if prefix in TEAM_NAMES and number.isdigit() and prefix != team:
            return f"metadata field 'teams' puts agent {agent!r} in team {team!r}"
    return None


def _check_metadata(metadata: Any, where: str) -> None:
    """The metadata fields' types and values, each on its own (the arrays come after)."""
    if not isinstance(metadata, dict):
        raise EpisodeFormatError(f"{where}: metadata is a {type(metadata).__name__}, not a JSON object")
    for key in REQUIRED_METADATA:
        if key not in metadata:
            raise EpisodeFormatError(f"{where}: metadata has no {key!r} field")
    if metadata["format"] != FORMAT_NAME:
        raise EpisodeFormatError(f"{where}: metadata field 'format' is {metadata['format']!r}, "
                                 f"expected {FORMAT_NAME!r}")
    version = metadata["format_version"]
    if not _is_whole(version) or not 1 <= version <= FORMAT_VERSION:
        raise EpisodeFormatError(f"{where}: metadata field 'format_version' is {version!r}, expected a version "
                                 f"from 1 to {FORMAT_VERSION}")
    problem = _names_problem(metadata["agents"], metadata["teams"])
    for key, value in metadata.items():
        problem = problem or _field_problem(key, value, metadata["agents"])
    if problem:
        raise EpisodeFormatError(f"{where}: {problem}")


# ---------------------------------------------------------------------------------------- recorder
def _numbers(value: Any, where: str, field: str) -> np.ndarray:
    """``value`` as a numpy array of real numbers, or RecordingError naming ``field``."""
    try:
        array = np.asarray(value)
    except Exception as error:  # e.g. a torch tensor that requires grad, a ragged list
        raise RecordingError(f"{where}: {field} cannot be read as numbers ({type(error).__name__}: {error})") from None
    if array.dtype.kind not in _REAL_KINDS:
        kind = type(value).__name__
        raise RecordingError(f"{where}: {field} must be real numbers, got {kind} of dtype {array.dtype}")
    return array


def _cast(array: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """``array`` as ``dtype``; a value too large for it becomes infinite (and `_within` refuses it)."""
    with np.errstate(over="ignore", invalid="ignore"):
        return array.astype(dtype)


def _within(array: np.ndarray, bounds: Any, where: str, field: str) -> np.ndarray:
    """``array`` if it is finite and within ``bounds`` (low, high; numbers or arrays broadcast to
    its shape), else RecordingError naming ``field`` and the first element that is not."""
    if np.isfinite(array).all() and (bounds is None or ((array >= bounds[0]) & (array <= bounds[1])).all()):
        return array  # the usual case, without the broadcasts the message below needs
    bad = ~np.isfinite(array)
    low = high = None
    if not bad.any() and bounds is not None:
        low, high = (np.broadcast_to(b, array.shape) for b in bounds)
        bad = (array < low) | (array > high)
    if not bad.any():
        return array
    index = _first(np.atleast_1d(bad))
    flat = int(np.ravel_multi_index(index, np.atleast_1d(bad).shape))
    value = array.reshape(-1)[flat]
    at = "" if array.ndim == 0 else f" at element {index[0] if array.ndim == 1 else index}"
    if low is None:
        raise RecordingError(f"{where}: {field} holds {value}{at}, not a finite number")
    raise RecordingError(f"{where}: {field} holds {value:g}{at}, outside its space "
                         f"[{low.reshape(-1)[flat]:g}, {high.reshape(-1)[flat]:g}]")


def _fits(bounds: tuple[np.ndarray, np.ndarray] | None, shape: tuple[int, ...]) -> bool:
    """Whether ``bounds`` broadcast to arrays of ``shape``."""
    if bounds is None:
        return True
    try:
        return np.broadcast_shapes(bounds[0].shape, bounds[1].shape, shape) == shape
    except ValueError:
        return False


def _bounds(bounds: Any, name: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(low, high) as float arrays, from a pair of numbers or arrays (a space's low and high)."""
    if bounds is None:
        return None
    try:
        low, high = (np.asarray(b, dtype=np.float64) for b in bounds)
        np.broadcast_shapes(low.shape, high.shape)
    except (TypeError, ValueError) as error:
        raise RecordingError(f"EpisodeRecorder: {name} must be (low, high), numbers or arrays ({error})") from None
    if np.isnan(low).any() or np.isnan(high).any() or (low > high).any():
        raise RecordingError(f"EpisodeRecorder: {name} must be (low, high) with low <= high, got {bounds!r}")
    return low, high


def _json_fields(fields: Mapping[str, Any], where: str, agents: list[str]) -> dict[str, Any]:
    """``fields`` as a dict if every value can be stored as JSON (and those the format knows hold
    what they should), else RecordingError naming the field."""
    if not isinstance(fields, Mapping):
        raise RecordingError(f"{where}: metadata must be a dict, got {type(fields).__name__}")
    for key, value in fields.items():
        if not isinstance(key, str):
            raise RecordingError(f"{where}: metadata field names must be text, got {key!r}")
        if key in RECORDER_METADATA:
            raise RecordingError(f"{where}: metadata field {key!r} is the recorder's own; give another name")
        try:
            json.dumps(value)
        except (TypeError, ValueError) as error:
            raise RecordingError(f"{where}: metadata field {key!r} cannot be stored as JSON ({error})") from None
        problem = _field_problem(key, value, agents)
        if problem:
            raise RecordingError(f"{where}: {problem}")
    return dict(fields)


class EpisodeRecorder:
    """Accumulates an episode step by step from the env's dicts, then gives an `Episode`.

    ``agents`` fixes the order of the N axis and ``teams`` the team name of each; extra
    ``metadata`` (task, scenario, seed, ...) is stored with the record. ``observation_bounds``
    and ``state_bounds`` are the spaces' ``(low, high)`` (numbers, or arrays such as a Box's
    ``low`` and ``high``); without them the metadata's ``[low, high]`` fields are used.

    Every value is checked when it is given, against what the record can hold and the PettingZoo
    contract (an agent in the game acts and gets a reward, a termination, a truncation and an
    observation at each step); a value that does not fit raises `RecordingError` naming the step,
    the field and the agent, and that step is not recorded, so what was recorded before it can
    still be saved.
    """

    def __init__(
        self,
        agents: Sequence[str],
        teams: Sequence[str],
        metadata: Mapping[str, Any] | None = None,
        *,
        observation_bounds: Any = None,
        state_bounds: Any = None,
    ) -> None:
        where = "EpisodeRecorder"
        agents, teams = list(agents), list(teams)
        problem = _names_problem(agents, teams)
        if problem:
            raise RecordingError(f"{where}: {problem}")
        fields = _json_fields(metadata or {}, where, agents)
        given = {"observation_bounds": observation_bounds, "state_bounds": state_bounds}
        self._bounds = {name: _bounds(fields.get(name) if bounds is None else bounds, name)
                        for name, bounds in given.items()}
        for name, bounds in self._bounds.items():
            if bounds is not None:
                fields[name] = [float(bounds[0].min()), float(bounds[1].max())]
        self.agents = agents
        self.teams = teams
        self._index = {agent: i for i, agent in enumerate(self.agents)}
        self.metadata = {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "tank_version": tank_version(),
            **fields,
            "agents": self.agents,
            "teams": self.teams,
        }
        self._obs_template: np.ndarray | None = None
        self._state_template: np.ndarray | None = None
        self._observations: list[np.ndarray] = []
        self._observed: list[np.ndarray] = []
        self._alive: list[np.ndarray] = []
        self._states: list[np.ndarray] = []
        self._steps: dict[str, list[np.ndarray]] = {name: [] for name in STEP_ARRAYS}

    @property
    def num_steps(self) -> int:
        """Steps recorded so far."""
        return len(self._steps["actions"])

    def in_game(self) -> list[str]:
        """The agents in the game after the last recorded step (or the reset)."""
        if not self._alive:
            return []
        return [agent for agent, alive in zip(self.agents, self._alive[-1]) if alive]

    def update_metadata(self, **fields: Any) -> None:
        """Add or replace metadata fields (e.g. the outcome, at the end); each must be storable as JSON."""
        self.metadata.update(_json_fields(fields, "EpisodeRecorder", self.agents))

    def reset(self, observations: Mapping[str, np.ndarray], state: np.ndarray | None = None) -> None:
        """Start the episode with the observations returned by ``env.reset()``."""
        if self._observations:
            raise RuntimeError("EpisodeRecorder.reset: the episode has already started; make a new recorder")
        where = "EpisodeRecorder reset"
        if not isinstance(observations, Mapping) or not observations:
            raise RecordingError(f"{where}: observations must be a dict agent -> observation with at least one agent, "
                                 f"got {observations!r:.80}")
        for agent in observations:
            self._agent_slot(agent, where)
        first_agent = next(iter(observations))
        first = _numbers(observations[first_agent], where, f"observations[{first_agent!r}]")
        template = _blank(first.shape, first.dtype)
        if not _fits(self._bounds["observation_bounds"], first.shape):
            raise RecordingError(f"{where}: observation_bounds of shape {self._bounds['observation_bounds'][0].shape} "
                                 f"do not fit observations of shape {first.shape}")
        self._obs_template = template
        try:
            rows, observed = self._observation_rows(observations, where)
            state_row = self._state_row(state, where, first=True)
        except RecordingError:
            self._obs_template = None
            raise
        self._observations.append(rows)
        self._observed.append(observed)
        self._alive.append(observed.copy())
        if state_row is not None:
            self._states.append(state_row)

    def step(
        self,
        actions: Mapping[str, np.ndarray],
        observations: Mapping[str, np.ndarray],
        rewards: Mapping[str, float],
        terminations: Mapping[str, bool],
        truncations: Mapping[str, bool],
        state: np.ndarray | None = None,
    ) -> None:
        """Record one ``env.step(actions)`` and what it returned; RecordingError (and nothing
        recorded) if any of it could not be saved."""
        if not self._observations:
            raise RuntimeError("EpisodeRecorder.step called before reset")
        where = f"EpisodeRecorder step {self.num_steps}"
        acting = self._alive[-1]
        given = {"actions": actions, "observations": observations, "rewards": rewards,
                 "terminations": terminations, "truncations": truncations}
        for field, entries in given.items():
            if not isinstance(entries, Mapping):
                raise RecordingError(f"{where}: {field} must be a dict agent -> value, got {type(entries).__name__}")
            for agent in entries:
                if not acting[self._agent_slot(agent, where)]:
                    if field == "actions":
                        raise RecordingError(f"{where}: agent {agent!r} acted but had already left the game")
                    raise RecordingError(f"{where}: {field}[{agent!r}] given, but agent {agent!r} had already left "
                                         f"the game")
        n = len(self.agents)
        action_rows = _blank((n, ACTION_SIZE), np.dtype(np.float32))
        for agent, action in actions.items():
            field = f"actions[{agent!r}]"
            array = _numbers(action, where, field)
            if array.shape != (ACTION_SIZE,):
                raise RecordingError(f"{where}: {field} has shape {array.shape}, expected ({ACTION_SIZE},)")
            action_rows[self._index[agent]] = _within(_cast(array, np.dtype(np.float32)), ACTION_BOUNDS, where, field)
        reward_row = _blank((n,), np.dtype(np.float32))
        for agent, reward in rewards.items():
            field = f"rewards[{agent!r}]"
            array = _numbers(reward, where, field)
            if array.shape != ():
                raise RecordingError(f"{where}: {field} must be one number, got shape {array.shape}")
            reward_row[self._index[agent]] = _within(_cast(array, np.dtype(np.float32)), None, where, field)
        ends = {field: self._flags(given[field], where, field) for field in ("terminations", "truncations")}
        obs_rows, observed = self._observation_rows(observations, where)
        state_row = self._state_row(state, where, first=False)
        for field, entries in given.items():
            missing = [agent for agent in self.agents if acting[self._index[agent]] and agent not in entries]
            if missing:
                raise RecordingError(f"{where}: {field} has no entry for agents {missing}, which are in the game")
        self._steps["actions"].append(action_rows)
        self._steps["rewards"].append(reward_row)
        self._steps["terminations"].append(ends["terminations"])
        self._steps["truncations"].append(ends["truncations"])
        self._observations.append(obs_rows)
        self._observed.append(observed)
        # PettingZoo: an agent that terminates or truncates leaves env.agents for good.
        self._alive.append(acting & ~(ends["terminations"] | ends["truncations"]))
        if state_row is not None:
            self._states.append(state_row)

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
            raise RecordingError(f"{where}: unknown agent {agent!r}; recorded agents are {known}") from None

    def _flags(self, entries: Mapping[str, Any], where: str, field: str) -> np.ndarray:
        mask = np.zeros(len(self.agents), dtype=np.bool_)
        for agent, flag in entries.items():
            if not isinstance(flag, (bool, np.bool_)):
                raise RecordingError(f"{where}: {field}[{agent!r}] is {flag!r} ({type(flag).__name__}), not a bool")
            mask[self._index[agent]] = flag
        return mask

    def _observation_rows(self, observations: Mapping[str, Any], where: str) -> tuple[np.ndarray, np.ndarray]:
        """The (N, *obs_shape) row of one time, and which agents it observes."""
        template = self._obs_template
        assert template is not None
        rows = np.broadcast_to(template, (len(self.agents), *template.shape)).copy()
        observed = np.zeros(len(self.agents), dtype=np.bool_)
        for agent, obs in observations.items():
            field = f"observations[{agent!r}]"
            array = _numbers(obs, where, field)
            if array.shape != template.shape:
                raise RecordingError(f"{where}: {field} has shape {array.shape}, expected {template.shape}")
            if not np.can_cast(array.dtype, template.dtype, casting="same_kind"):
                raise RecordingError(f"{where}: {field} has dtype {array.dtype}; the record's observations are "
                                     f"{template.dtype} (from the reset)")
            slot = self._agent_slot(agent, where)
            rows[slot] = _within(_cast(array, template.dtype), self._bounds["observation_bounds"], where, field)
            observed[slot] = True
        return rows, observed

    def _state_row(self, state: Any, where: str, *, first: bool) -> np.ndarray | None:
        """``state`` as the row to record, checked; None when states are not recorded."""
        recording = bool(self._states) if not first else state is not None
        if state is None:
            if recording:
                raise RecordingError(f"{where}: a state was recorded before but not now")
            return None
        if not recording:
            raise RecordingError(f"{where}: states must be given at reset and at every step, or never")
        array = _numbers(state, where, "state")
        if first:
            if not _fits(self._bounds["state_bounds"], array.shape):
                raise RecordingError(f"{where}: state_bounds of shape {self._bounds['state_bounds'][0].shape} do not "
                                     f"fit states of shape {array.shape}")
            self._state_template = array
        template = self._state_template
        assert template is not None
        if array.shape != template.shape:
            raise RecordingError(f"{where}: state has shape {array.shape}, expected {template.shape}")
        if not np.can_cast(array.dtype, template.dtype, casting="same_kind"):
            raise RecordingError(f"{where}: state has dtype {array.dtype}; the record's states are {template.dtype}")
        return _within(_cast(array, template.dtype), self._bounds["state_bounds"], where, "state")


# ---------------------------------------------------------------------------------------- files
def _temporary_path(path: Path) -> Path:
    """Where `save_episode` writes before it renames (in the target's folder, so the rename is atomic)."""
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


def check_record_target(path: str | os.PathLike[str]) -> Path:
    """``path`` as a Path if a record can be saved there, else RecordTargetError naming it and why.

    A record target is a file name ending in ``.npz`` (a record is a NumPy archive), not a
    directory nor another kind of file, in a folder that exists (a mistyped folder is not
    made) and takes new files (tried with the temporary file that `save_episode` writes
    first). Called before a game starts, so that no game is played into a path that cannot
    take it.
    """
    text = os.fsdecode(path) if isinstance(path, (str, bytes, os.PathLike)) else None
    if text is None:
        raise RecordTargetError(f"{path!r}: a record target is a file name, not a {type(path).__name__}")
    if not text.strip():
        raise RecordTargetError(f"{text!r}: an empty file name")
    target = Path(text)
    if target.is_dir():
        raise RecordTargetError(f"{target}: is a directory; name a file in it, e.g. {target / 'episode.npz'}")
    if target.exists() and not target.is_file():
        raise RecordTargetError(f"{target}: exists and is not a regular file")
    if target.suffix.lower() != RECORD_SUFFIX:
        raise RecordTargetError(f"{target}: a record is a NumPy archive, its file name ends in {RECORD_SUFFIX} "
                                f"(e.g. {target.name}{RECORD_SUFFIX})")
    folder = target.parent
    if not folder.is_dir():
        existing = next((part for part in (folder, *folder.parents) if part.exists()), None)
        if existing is not None and not existing.is_dir():
            raise RecordTargetError(f"{target}: {existing} is a file, not a folder")
        raise RecordTargetError(f"{target}: folder {folder} does not exist")
    probe = _temporary_path(target)
    try:
        descriptor = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:  # a leftover of an earlier run: the folder takes files
        return target
    except OSError as error:
        raise RecordTargetError(f"{target}: cannot write in folder {folder} ({error.strerror or error})") from None
    os.close(descriptor)
    probe.unlink()
    return target


def partial_record_path(path: str | os.PathLike[str]) -> Path:
    """Where a game recorded to ``path`` that stopped before its end keeps its steps:
    ``x.npz`` -> ``x.partial.npz``, beside it."""
    path = Path(path)
    stem = path.name[: -len(path.suffix)] if path.suffix else path.name
    return path.with_name(f"{stem}.partial{path.suffix or RECORD_SUFFIX}")


def save_episode(path: str | os.PathLike[str], episode: Episode) -> Path:
    """Write ``episode`` to ``path`` as a compressed .npz; the file appears whole or not at all."""
    path = Path(path)
    episode.validate(str(path))
    arrays = episode.arrays()
    arrays["metadata"] = np.array(json.dumps(episode.metadata))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_path = _temporary_path(path)
    try:
        with open(tmp_path, "wb") as tmp:  # a file object: numpy adds no ".npz" to the name
            np.savez_compressed(tmp, **arrays)
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    return path


def keep_episode(path: str | os.PathLike[str], episode: Episode) -> SavedRecord:
    """Save ``episode`` to ``path`` as `save_episode` does; if ``path`` cannot be written (its
    folder was removed, the disk is full, ...), to a new file in the system's temporary folder,
    with the reason in ``problem``. Raises OSError only when neither can be written."""
    path = Path(path)
    try:
        return SavedRecord(save_episode(path, episode))
    except OSError as error:
        problem = f"cannot write {path} ({error.strerror or error})"
    descriptor, name = tempfile.mkstemp(prefix="tank-episode-", suffix=RECORD_SUFFIX)
    os.close(descriptor)
    try:
        fallback = save_episode(name, episode)
    except OSError as error:
        Path(name).unlink(missing_ok=True)
        raise OSError(f"{problem}, nor in {tempfile.gettempdir()} ({error.strerror or error})") from error
    return SavedRecord(fallback, f"{problem}; the record is saved in {fallback} instead")


def load_episode(path: str | os.PathLike[str]) -> Episode:
    """Read a record written by `save_episode` (or ``python -m tank.play --record``), checked as
    `Episode.validate` says; EpisodeFormatError naming the file and the field otherwise."""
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
    text = contents.pop("metadata")
    if text.shape != () or text.dtype.kind != "U":
        raise EpisodeFormatError(f"{path}: array 'metadata' is {text.dtype} of shape {text.shape}, "
                                 f"not one JSON string")
    try:
        metadata = json.loads(str(text))
    except json.JSONDecodeError as error:
        raise EpisodeFormatError(f"{path}: metadata is not valid JSON ({error})") from error
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT_NAME:
        raise EpisodeFormatError(f"{path}: metadata does not name the format {FORMAT_NAME!r}")
    version = metadata.get("format_version")
    if not _is_whole(version) or version > FORMAT_VERSION:
        raise EpisodeFormatError(
            f"{path}: record format_version {version!r}; this tank package reads up to {FORMAT_VERSION}"
        )
    arrays = {name: contents[name] for name in (*TIME_ARRAYS, *STEP_ARRAYS)}
    episode = Episode(metadata=metadata, states=contents.pop("states", None), **arrays)
    episode.validate(str(path))
    return episode
