"""The checkpoint format: a trained team saved and loaded without running foreign code, and the env it was trained on.

The algorithm scripts write checkpoints with :func:`save_checkpoint` (``--save-model``, ``--checkpoint-interval``);
everything that reads one (``python -m cleanrl_marl.evaluation``, the tank play tool, the Q-bias tool, a pool of
frozen opponents) uses :func:`load_checkpoint`, and :func:`run_env_options` turns a run's arguments into the
options of the env it was trained on (the scripts make their envs with it, so the two cannot disagree).

A checkpoint is a ``torch.save`` of plain values only, loaded with ``torch.load(weights_only=True)``:

- ``format``, ``algorithm``, ``args`` (the run's arguments), ``agents``, ``observation_sizes``,
  ``action_sizes``;
- ``state_dicts``: the script's networks by name (``actors`` is a list, one per agent), to resume
  or inspect training;
- ``actor_programs``: one ``torch.export`` program per agent (bytes) mapping a batch of the
  agent's observations to actions in [-1, 1], and ``critic_1_program``: every agent's first
  critic, ``(joint_obs (B, J), joint_actions (n_agents, B, A)) -> (n_agents, B)``. Programs are
  graphs of tensor operations, not pickled code, so a shared checkpoint runs nothing but them,
  and a script whose networks were edited still loads.

A file that is not such a checkpoint (missing, empty, text, another archive, cut short, damaged) raises
:class:`CheckpointError`, naming the file and what is wrong, before anything of it reaches torch.export;
the programs are loaded when first used, after :meth:`Checkpoint.check_fits` has compared the checkpoint's
sizes with the env's (a program accepts only the observation sizes it was exported with).

This module imports only torch and numpy (no env, no opponent), so every other module of the package may use it.
"""

from __future__ import annotations

import copy
import functools
import io
import os
import pickle
import re
import zipfile
from pathlib import Path
from typing import Any, Callable, Mapping, Protocol, Sequence

import numpy as np
import torch

CHECKPOINT_FORMAT = 1
REQUIRED_KEYS = ("format", "algorithm", "args", "agents", "observation_sizes", "action_sizes",
                 "state_dicts", "actor_programs", "critic_1_program")
ENV_OPTIONS = ("reward_mode", "mpe_backend", "max_cycles", "scenario", "action_mask", "opponent")
"""The ``Args`` fields that are ``make_env`` options: a run's envs are made from them, a checkpoint's ``args`` keeps them."""
Policy = Callable[[list[np.ndarray]], list[np.ndarray]]
"""Per-agent observation arrays (num_envs, obs_i) -> per-agent actions (num_envs, act_i) in [-1, 1]."""


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used: ``str()`` reads ``<file>: <what is wrong>``."""

    def __init__(self, path: str | Path, problem: str):
        self.path, self.problem = Path(path), problem
        super().__init__(f"{path}: {problem}")


def run_env_options(run_args: Mapping[str, Any]) -> dict[str, Any]:
    """The ``make_env`` options of a run's envs, from its arguments: a script's ``vars(args)`` or a checkpoint's
    ``args``; the envs are ``make_env(run_args["env"], num_envs, **run_env_options(run_args))``.

    A field the run did not record (a checkpoint of an older version) is left out: make_env's default, the env's own.
    """
    return {key: run_args[key] for key in ENV_OPTIONS if key in run_args}


def policy_from_actors(actors: Sequence[Callable], device: str | torch.device = "cpu") -> Policy:
    """The deterministic joint policy of per-agent actors (a run's modules, or a checkpoint's programs)."""

    def policy(observations: list[np.ndarray]) -> list[np.ndarray]:
        with torch.no_grad():
            return [actor(torch.as_tensor(obs, dtype=torch.float32, device=device)).cpu().numpy()
                    for actor, obs in zip(actors, observations)]

    return policy


class OneSeed(torch.nn.Module):
    """Seed ``k`` of a network that trains several seeds at once (the scripts' networks carry a leading seed axis
    on every parameter and tensor) as a network of its own: a copy of its parameters, inputs and outputs without
    the seed axis. What a checkpoint exports and an evaluation plays: the network of seed k's run alone."""

    def __init__(self, module: torch.nn.Module, k: int):
        super().__init__()
        self.module = copy.deepcopy(module)
        for param in self.module.parameters():
            param.data = param.data[k : k + 1].clone()

    def forward(self, x: torch.Tensor, y: torch.Tensor | None = None) -> torch.Tensor:
        """An actor's observations, or a critic's (joint observations, joint actions), without the seed axis."""
        inputs = (x,) if y is None else (x, y)
        return self.module(*(one.unsqueeze(0) for one in inputs)).squeeze(0)


class TrainingEnvs(Protocol):
    """What a checkpoint records of the envs it was trained on (a ``VecEnv`` has it)."""

    agents: list[str]
    num_agents: int
    observation_sizes: list[int]
    action_sizes: list[int]


def _exported(module: torch.nn.Module, example_inputs: tuple, batch_dims: Sequence[int]) -> bytes:
    """``module`` as a ``torch.export`` program with a dynamic batch size, serialised to bytes."""
    module = copy.deepcopy(module).cpu().eval()
    example_inputs = tuple(x.cpu() for x in example_inputs)
    batch = torch.export.Dim("batch", min=1, max=1 << 24)
    dynamic = tuple({dim: batch} for dim in batch_dims)
    program = torch.export.export(module, example_inputs, dynamic_shapes=dynamic)
    buffer = io.BytesIO()
    torch.export.save(program, buffer)
    return buffer.getvalue()


def save_checkpoint(path: str | Path, algorithm: str, args: Any, envs: TrainingEnvs,
                    actors: Sequence[torch.nn.Module], critic_1: torch.nn.Module, state_dicts: dict[str, Any]) -> None:
    """Write a checkpoint (see the module docstring), making its folder where needed. ``args`` is the script's ``Args``."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    example_batch = 4  # any size above 1: a size-1 example would be specialised by the export
    actor_programs = [
        _exported(actor, (torch.zeros(example_batch, size),), [0]) for actor, size in zip(actors, envs.observation_sizes)
    ]
    critic_inputs = (torch.zeros(example_batch, sum(envs.observation_sizes)),
                     torch.zeros(envs.num_agents, example_batch, sum(envs.action_sizes)))
    partial = Path(f"{path}.partial")  # written whole, then renamed: a pool reading the folder never sees half a file
    torch.save({
        "format": CHECKPOINT_FORMAT, "algorithm": algorithm, "args": dict(vars(args)), "agents": list(envs.agents),
        "observation_sizes": list(envs.observation_sizes), "action_sizes": list(envs.action_sizes),
        "state_dicts": {name: _to_cpu(value) for name, value in state_dicts.items()},
        "actor_programs": actor_programs, "critic_1_program": _exported(critic_1, critic_inputs, [0, 1]),
    }, partial)
    os.replace(partial, path)


def _to_cpu(value: Any) -> Any:
    if isinstance(value, torch.Tensor):
        return value.cpu()
    if isinstance(value, dict):
        return {key: _to_cpu(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_cpu(item) for item in value]
    return value


class Checkpoint:
    """A loaded checkpoint: its file, its plain values (``info``) and, loaded when first used, the actors
    and every agent's first critic (on CPU)."""

    def __init__(self, path: str | Path, info: dict[str, Any]):
        self.path, self.info = Path(path), info

    @property
    def args(self) -> dict[str, Any]:
        """The arguments of the run that wrote it (its ``Args`` as a dict)."""
        return self.info["args"]

    @property
    def env_id(self) -> str:
        """The env id it was trained on (its env's other options: :func:`run_env_options` of :attr:`args`)."""
        return self.args["env"]

    @property
    def agents(self) -> list[str]:
        return list(self.info["agents"])

    def training_scenario(self) -> str | None:
        """The scenario workbook it was trained on (``--scenario``; None: the env's own map), checked to be there."""
        scenario = self.args.get("scenario")
        if scenario is not None and not Path(scenario).is_file():
            raise CheckpointError(self.path, f"trained on the scenario {scenario}, which is not there "
                                             "(a relative path is read from the current folder)")
        return scenario

    @functools.cached_property
    def actors(self) -> list[Callable[[torch.Tensor], torch.Tensor]]:
        """One program per agent: a batch of its observations (B, obs_i) -> actions (B, act_i) in [-1, 1]."""
        return [self._program(data, f"actor {k}") for k, data in enumerate(self.info["actor_programs"])]

    @functools.cached_property
    def critic_1(self) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
        """Every agent's first critic: (joint_obs (B, J), joint_actions (n_agents, B, A)) -> (n_agents, B)."""
        return self._program(self.info["critic_1_program"], "critic")

    def policy(self) -> Policy:
        """The actors' deterministic joint policy."""
        return policy_from_actors(self.actors)

    def check_fits(self, where: str, observation_sizes: Sequence[int], action_sizes: Sequence[int],
                   agents: Sequence[str] | None = None) -> None:
        """Raise :class:`CheckpointError` unless the agents ``where`` describes (e.g. "the env of its scenario
        x.xlsx") have the checkpoint's observation and action sizes (and, given ``agents``, its agents): before
        its programs run, which accept only the sizes they were exported with."""
        sizes = list(self.info["observation_sizes"]), list(self.info["action_sizes"])
        if agents is not None and list(agents) != self.agents:
            raise CheckpointError(self.path, f"trained for the agents {self.agents}; {where} has {list(agents)}: "
                                             "another scenario or env?")
        if sizes != (list(observation_sizes), list(action_sizes)):
            raise CheckpointError(self.path, f"trained on {len(sizes[0])} agents of observation sizes {sizes[0]} and "
                                             f"action sizes {sizes[1]}; {where} has {list(observation_sizes)} and "
                                             f"{list(action_sizes)}: another scenario or env?")

    def check_fits_team(self, where: str, team: str, agents: Sequence[str], observation_sizes: Sequence[int],
                        action_sizes: Sequence[int]) -> None:
        """:meth:`check_fits` for the tanks of ``team`` (the agents named ``{team}_i``) among all of a game's
        ``agents``, whose sizes are given in the same order: a team checkpoint drives one side of a game."""
        mine = [j for j, agent in enumerate(agents) if agent.startswith(f"{team}_")]
        self.check_fits(where, [observation_sizes[j] for j in mine], [action_sizes[j] for j in mine])

    def _program(self, data: bytes, what: str) -> Callable:
        try:
            return torch.export.load(io.BytesIO(data)).module()
        except Exception as error:  # torch.export raises many kinds on bytes it cannot read
            raise CheckpointError(self.path, f"its {what}'s program cannot be loaded ({_first_line(error)})") from None


RUN_CHECKPOINT = re.compile(r"step_(\d+)\.cleanrl_model")  # a run's --checkpoint-interval files


def run_checkpoints(run_dir: str | Path, from_step: int = 0) -> list[tuple[int, Path]]:
    """``(step, path)`` of the checkpoints a run wrote with ``--checkpoint-interval`` (``RUN/checkpoints/
    step_N.cleanrl_model``), in step order (numeric, not the names'), from ``from_step`` on."""
    folder = Path(run_dir) / "checkpoints"
    if not folder.is_dir():
        raise FileNotFoundError(f"{run_dir}: no checkpoints/ folder (was the run made with --checkpoint-interval?)")
    found = [(int(match.group(1)), path) for path in folder.iterdir()
             if (match := RUN_CHECKPOINT.fullmatch(path.name)) and int(match.group(1)) >= from_step]
    if not found:
        raise FileNotFoundError(f"{folder}: no step_<N>.cleanrl_model checkpoints from step {from_step} on")
    return sorted(found)


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Read a checkpoint written by ``--save-model``; refuse files that carry pickled objects, and raise
    :class:`CheckpointError` naming the file for anything else that is not such a checkpoint."""
    path = Path(path)
    _check_file(path)
    try:
        info = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        raise CheckpointError(
            path, f"refused: the file holds pickled Python objects, not only plain values and tensors, so loading it "
                  f"could run code it carries. cleanrl-marl checkpoints never do; this one was not written by "
                  f"--save-model (or by an older version). Details: {str(error).splitlines()[-1]}"
        ) from None
    except (RuntimeError, EOFError, KeyError, ValueError, OSError) as error:  # torch's reader on a damaged file
        raise CheckpointError(path, f"not a readable checkpoint: torch.load fails ({_first_line(error)})") from None
    _check_info(path, info)
    return Checkpoint(path, info)


ZIP_START = b"PK\x03\x04"  # torch.save writes a zip archive


def _check_file(path: Path) -> None:
    """What the file shows before torch reads it: there, not empty, not text, a whole archive of torch.save's."""
    if not path.exists():
        raise CheckpointError(path, "no such file")
    if not path.is_file():
        raise CheckpointError(path, "not a file (a checkpoint is one .cleanrl_model file)")
    try:
        size = path.stat().st_size
        with open(path, "rb") as file:
            head = file.read(4096)
    except OSError as error:
        raise CheckpointError(path, f"cannot be read: {error.strerror}") from None
    if size == 0:
        raise CheckpointError(path, "an empty file (0 bytes), not a checkpoint")
    if not head.startswith(ZIP_START):
        if _is_text(head):
            raise CheckpointError(path, "a text file, not a checkpoint (a checkpoint is the zip archive torch.save writes)")
        return  # torch.load tells a pickle from something else
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
    except zipfile.BadZipFile:
        raise CheckpointError(path, f"cut short or damaged: a zip archive of {size:,} bytes without its end "
                                    "(copied or written only in part?)") from None
    if not any(name.endswith("/data.pkl") for name in names):  # torch.save's layout: <name>/data.pkl, <name>/data/...
        kind = "an .xlsx workbook" if "xl/workbook.xml" in names else "a zip archive"
        shown = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
        raise CheckpointError(path, f"{kind}, not a checkpoint (it holds {shown}; torch.save's archive holds data.pkl)")


def _is_text(head: bytes) -> bool:
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError as error:  # a character cut at the end of the head is still text
        if error.reason != "unexpected end of data":
            return False
        text = head[: error.start].decode("utf-8")
    return all(character.isprintable() or character in "\t\n\r\f" for character in text)


def _check_info(path: Path, info: Any) -> None:
    """The plain values are those --save-model writes: every key, this format, one entry per agent."""
    if not isinstance(info, dict) or any(key not in info for key in REQUIRED_KEYS):
        missing = [key for key in REQUIRED_KEYS if not isinstance(info, dict) or key not in info]
        raise CheckpointError(path, f"not a cleanrl-marl checkpoint: missing keys {missing}")
    if info["format"] != CHECKPOINT_FORMAT:
        raise CheckpointError(path, f"checkpoint format {info['format']!r}, this version reads {CHECKPOINT_FORMAT}")
    agents = info["agents"]
    per_agent = {"agents": str, "observation_sizes": int, "action_sizes": int, "actor_programs": bytes}
    damaged = [key for key, kind in per_agent.items()
               if not (isinstance(info[key], list) and len(info[key]) == len(agents) > 0
                       and all(isinstance(value, kind) for value in info[key]))]
    if not isinstance(info["args"], dict) or not isinstance(info["args"].get("env"), str):
        damaged.append("args")
    if not isinstance(info["critic_1_program"], bytes):
        damaged.append("critic_1_program")
    if damaged:
        raise CheckpointError(path, f"damaged: {', '.join(damaged)} not as --save-model writes them "
                                    "(args a dict with the env id; one agent name, size and program per agent)")


def _first_line(error: BaseException) -> str:
    lines = str(error).strip().splitlines()
    return f"{type(error).__name__}: {lines[0]}" if lines else type(error).__name__
