"""Play the tank game against a trained team, or let trained teams play each other.

    python -m cleanrl_marl.play pvai runs/tank_battle__m2atd3__1__1700000000/m2atd3.cleanrl_model
    python -m cleanrl_marl.play aivai RED.cleanrl_model BLUE.cleanrl_model --headless --record battle.npz
    python -m cleanrl_marl.play aivai RED.cleanrl_model --difficulty hard --headless --record vs_bot.npz
    python -m cleanrl_marl.play aivai runs/tank_scoring__matd3__1__1700000000/matd3.cleanrl_model   # watch
    python -m cleanrl_marl.play aivai --pretrained scoring          # watch the team that ships with the project
    python -m cleanrl_marl.play pvai                                # you against the strongest level that ships
    python -m cleanrl_marl.play pvai --level 1                      # ... or the weakest
    python -m cleanrl_marl.play pvai --teammates bot:easy           # your other tanks: the easy bot

``pvai``: you (WASD + SPACE, ``--human-team``, blue by default) against the checkpoint's team in a
window; without one, against a difficulty level that ships with the project (``--level N``, 1 the
weakest, :data:`LEVELS`; by default the strongest) on the people's battle, and while no level ships,
against the battle team. Your other tanks (``--teammates``) are driven by the same team by default,
playing your side (tank k by its actor k; on blue through ``mirror_blue``'s view), or by another
checkpoint file, or a scripted bot (``bot:easy``, ...). ``aivai``: the first checkpoint drives red,
the second (if given) blue, else the scripted bot (``--difficulty``) does. Any other option goes to
``python -m tank.play`` (``--seed``, ``--record``, ``--fps``, ``--rounds``, ``--max-steps``, ...);
pvai is a match of rounds that starts paused (ENTER). The task and scenario are the checkpoint's, and
the paper's action mask is applied when the checkpoint was trained with it.

This is the torch side of the tank play tool: ``tank`` itself never imports torch. A checkpoint's
actors are loaded with :func:`cleanrl_marl.checkpoints.load_checkpoint` (no pickled code runs), and every
checkpoint is checked against the team it drives before the game starts.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch

from cleanrl_marl.checkpoints import Checkpoint, CheckpointError, load_checkpoint, run_env_options
from cleanrl_marl.envs import REGISTRY, env_spec, make_env, tank_task
from cleanrl_marl.evaluation import INFERENCE_THREADS
from cleanrl_marl.flags import close_match
from tank.lineup import TEAMMATE_BOTS

TEAMS = ("red", "blue")
PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
# the trained teams that ship with the project (how each was trained and how strong it is: docs/tank.md#the-teams-that-ship)
PRETRAINED = {"scoring": "tank_scoring_matd3.cleanrl_model", "battle": "tank_battle_matd3.cleanrl_model"}
# pvai's --teammates: the opponent's checkpoint, a scripted bot, standing still, or a checkpoint file
TEAMMATE_CHOICES = ("checkpoint", *TEAMMATE_BOTS, "idle")


@dataclass(frozen=True)
class Level:
    """One difficulty level of ``pvai --level``: a people's-battle team that ships, and its league rating."""

    file: str
    """the checkpoint's file name in :data:`PRETRAINED_DIR`"""
    mu: float
    """its rating in the league that measured it (openskill's mean, ``python -m cleanrl_marl.league``)"""
    sigma: float
    """the uncertainty of that rating"""
    league: str
    """the league command that measured ``mu`` and ``sigma``"""


# The difficulty levels that ship, weakest first: --level 1 is LEVELS[0], the last is pvai's default. A module
# constant beside PRETRAINED, not a data file: it installs with the code (no package-data rule), a field
# missing or misspelt fails at import, not in a player's game, and tests swap it (monkeypatch). Empty: no
# level ships yet, and pvai keeps the battle team.
LEVELS_LEAGUE = ("python -m cleanrl_marl.league level:1 level:2 level:3 level:4 bot:easy bot:hard bot:rush "
                 "bot:defend --task people_battle --games 10")
LEVELS: tuple[Level, ...] = (
    Level("people_battle_level1.cleanrl_model", 14.65, 3.44, LEVELS_LEAGUE),
    Level("people_battle_level2.cleanrl_model", 20.19, 3.14, LEVELS_LEAGUE),
    Level("people_battle_level3.cleanrl_model", 23.47, 3.09, LEVELS_LEAGUE),
    Level("people_battle_level4.cleanrl_model", 34.40, 3.21, LEVELS_LEAGUE),
)


class LevelError(ValueError):
    """A ``--level`` that names no level: ``value`` and ``problem``; reads ``--level VALUE: PROBLEM`` (a caller
    that took the number from elsewhere, the league's ``level:N``, can say so from the same two parts)."""

    def __init__(self, value: int, problem: str):
        self.value, self.problem = value, problem
        super().__init__(f"--level {value}: {problem}")


def level_numbers() -> range:
    """The numbers of the levels that ship (:data:`LEVELS`), 1 the weakest; empty while none ships."""
    return range(1, len(LEVELS) + 1)


def level_path(number: int) -> Path:
    """The checkpoint of difficulty level ``number`` (1 the weakest); :class:`LevelError` for a number that names
    none, listing the levels."""
    if not LEVELS:
        raise LevelError(number, "no difficulty levels ship with the project yet")
    if number not in level_numbers():
        listed = ", ".join(f"{n} (mu {level.mu:.2f}, sigma {level.sigma:.2f})"
                           for n, level in zip(level_numbers(), LEVELS))
        raise LevelError(number, f"the levels are 1 (the weakest) to {len(LEVELS)} (the strongest): {listed}")
    return PRETRAINED_DIR / LEVELS[number - 1].file


def default_opponent_path() -> Path:
    """pvai's opponent without a checkpoint: the strongest level, or, while no level ships, the battle team."""
    return level_path(len(LEVELS)) if LEVELS else pretrained_path("battle")


def teammates_checkpoint(value: str, opponent: str) -> str | None:
    """The checkpoint file that ``--teammates value`` names (``opponent``'s for "checkpoint"), or None for a bot
    or "idle"; a value that is none of them raises ValueError, one line."""
    if value == "checkpoint":
        return opponent
    if value in TEAMMATE_CHOICES:
        return None
    if not Path(value).exists() and not value.endswith(".cleanrl_model"):  # no file, nor a checkpoint's name
        raise ValueError(f"--teammates: {value}: no such file, nor one of {', '.join(TEAMMATE_CHOICES)}"
                         f"{close_match(value, TEAMMATE_CHOICES)}")
    return value


def pretrained_path(name: str) -> Path:
    """The shipped checkpoint called ``name`` (a key of :data:`PRETRAINED`)."""
    if name not in PRETRAINED:
        raise ValueError(f"--pretrained {name!r}: the project ships {', '.join(sorted(PRETRAINED))}")
    return PRETRAINED_DIR / PRETRAINED[name]


def checkpoint_policy_factory(checkpoint: Checkpoint, name: str = "checkpoint") -> Callable[[str, Any, Any], Any]:
    """A tank.play policy factory: tank k of a team is driven by the checkpoint's actor k.

    Observations are team-relative (friendly units first) and, on the tank battles, blue's are mirrored
    (``--mirror-blue``), so a team trained as red drives blue.
    ``name`` is what the window's legend and the records call this driver.
    """

    def factory(agent: str, observation_space: Any, action_space: Any) -> Callable[[np.ndarray], np.ndarray]:
        index = int(agent.rsplit("_", 1)[1])
        if index >= len(checkpoint.agents):
            raise CheckpointError(checkpoint.path, f"{agent}: the checkpoint has {len(checkpoint.agents)} actors "
                                                   f"({checkpoint.agents})")
        if observation_space.shape != (checkpoint.info["observation_sizes"][index],):
            raise CheckpointError(checkpoint.path, f"{agent}: observation size {observation_space.shape} differs from "
                                                   f"the checkpoint's {checkpoint.info['observation_sizes'][index]}: "
                                                   "another scenario?")
        actor = checkpoint.actors[index]

        def policy(observation: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                action = actor(torch.as_tensor(observation, dtype=torch.float32)[None])[0]
            return action.numpy()

        return policy

    # tank.play labels a factory "module:qualname": make that say which checkpoint drives the team
    factory.__module__, factory.__qualname__ = "cleanrl_marl.play", name
    return factory


def _tank_argv(checkpoint: Checkpoint) -> list[str]:
    """tank.play options that reproduce the checkpoint's training env."""
    options = run_env_options(checkpoint.args)
    argv = ["--task", tank_task(checkpoint.env_id).name]
    if options.get("scenario"):
        argv += ["--scenario", options["scenario"]]
    if options.get("max_cycles"):
        argv += ["--max-steps", str(options["max_cycles"])]
    if env_spec(checkpoint.env_id).applies_action_mask(options.get("action_mask")):
        argv.append("--action-mask")
    if REGISTRY[checkpoint.env_id].kwargs.get("mirror_blue"):  # blue numbered (and, for a policy, seen) as in training
        argv.append("--mirror-blue")
    return argv


def check_drivers(drivers: dict[str, Checkpoint]) -> None:
    """Raise :class:`CheckpointError` unless every checkpoint (by the team it drives) was trained on a tank task,
    the first one's, with the sizes of its team in the first one's game: before any of them plays."""
    first = next(iter(drivers.values()))
    if tank_task(first.env_id) is None:
        tank_ids = [env_id for env_id in REGISTRY if tank_task(env_id)]
        raise CheckpointError(first.path, f"trained on {first.env_id!r}; play needs one of {tank_ids}")
    for checkpoint in drivers.values():
        if checkpoint.env_id != first.env_id:
            raise CheckpointError(checkpoint.path, f"trained on {checkpoint.env_id!r}; the game is {first.env_id!r} "
                                                   f"(of {first.path})")
    scenario = first.training_scenario()
    try:
        envs = make_env(first.env_id, 1, scenario=scenario, controlled_teams=tuple(drivers))
    except ValueError:  # a scenario, or a team it has no tanks of: tank.play refuses them with its own message
        return
    try:
        for team, checkpoint in drivers.items():
            checkpoint.check_fits_team(f"the {team} team of {scenario or 'the shipped map'}", team, envs.agents,
                                       envs.observation_sizes, envs.action_sizes)
    finally:
        envs.close()


def main(argv: Sequence[str] | None = None) -> int:
    """The ``python -m cleanrl_marl.play`` command; returns the exit status."""
    from tank import play as tank_play

    parser = argparse.ArgumentParser(prog="python -m cleanrl_marl.play", description=__doc__.splitlines()[0],
                                     epilog="Other options are passed to python -m tank.play (see its --help).")
    parser.add_argument("mode", choices=("pvai", "aivai"), help="pvai: you against a checkpoint; aivai: checkpoints "
                        "(or a checkpoint and the bot) against each other")
    parser.add_argument("checkpoints", nargs="*", help="pvai: one checkpoint; aivai: red's, and optionally blue's")
    parser.add_argument("--pretrained", metavar="NAME", help=f"a team that ships with the project instead of a "
                        f"checkpoint file, first in the list: {', '.join(sorted(PRETRAINED))}")
    levels = f"1 (the weakest) to {len(LEVELS)} (the strongest; pvai's default)" if LEVELS else "none ships yet"
    parser.add_argument("--level", type=int, metavar="N",
                        help=f"a difficulty level that ships, instead of a checkpoint file: {levels}")
    parser.add_argument("--human-team", choices=TEAMS, default="blue", help="pvai: your team (default blue)")
    parser.add_argument("--teammates", metavar="WHO", help="pvai: who drives your other tanks: checkpoint (the "
                        "opponent's team, playing your side: the default), a checkpoint file, "
                        f"{', '.join(TEAMMATE_BOTS)} or idle")
    parser.add_argument("--torch-threads", type=int, default=INFERENCE_THREADS,
                        help=f"torch threads of the trained teams (default {INFERENCE_THREADS}: smooth beside a training run)")
    args, tank_options = parser.parse_known_args(argv)
    if args.torch_threads < 1:
        parser.error(f"--torch-threads must be at least 1, got {args.torch_threads}")
    tank_play.check_record_option(parser, tank_options)  # before the checkpoints load, not after the game
    torch.set_num_threads(args.torch_threads)
    if args.level is not None:
        if args.checkpoints or args.pretrained:
            given = "--pretrained" if args.pretrained else "a checkpoint file"
            print(f"error: --level {args.level}: the level is the checkpoint; give --level or {given}, not both",
                  file=sys.stderr)
            return 2
        try:
            args.checkpoints.append(str(level_path(args.level)))
        except LevelError as error:
            print(f"error: {error}", file=sys.stderr)
            return 2
    if args.pretrained:
        try:
            args.checkpoints.insert(0, str(pretrained_path(args.pretrained)))
        except ValueError as error:
            parser.error(str(error))
    if args.mode == "pvai" and not args.checkpoints:
        args.checkpoints.append(str(default_opponent_path()))
    if not args.checkpoints:
        parser.error(f"{args.mode} needs a checkpoint file or --pretrained NAME ({', '.join(sorted(PRETRAINED))}), "
                     "or --level N")
    if len(args.checkpoints) > (1 if args.mode == "pvai" else 2):
        parser.error(f"{args.mode} takes {'one checkpoint' if args.mode == 'pvai' else 'one or two checkpoints'}, "
                     f"got {len(args.checkpoints)}")
    if args.teammates is not None and args.mode != "pvai":
        print("error: --teammates: only pvai has a person's team (aivai: no teammates)", file=sys.stderr)
        return 2
    teammates_path = None
    if args.mode == "pvai":
        mode_argv, teams = ["--mode", "pvb", "--human-team", args.human_team], [TEAMS[1 - TEAMS.index(args.human_team)]]
        try:
            teammates_path = teammates_checkpoint(args.teammates or "checkpoint", args.checkpoints[0])
        except ValueError as error:
            print(f"error: {error}", file=sys.stderr)
            return 2
        if teammates_path is None:
            mode_argv += ["--teammates", args.teammates]
    else:
        mode_argv, teams = ["--mode", "bvb"], TEAMS[: len(args.checkpoints)]
    paths = dict(zip(teams, args.checkpoints))
    if teammates_path is not None:  # the person's team: its checkpoint drives the tanks the person does not
        paths[args.human_team] = teammates_path
    try:
        loaded = {path: load_checkpoint(path) for path in dict.fromkeys(paths.values())}
        drivers = {team: loaded[path] for team, path in paths.items()}
        check_drivers(drivers)
    except CheckpointError as error:  # a file that cannot drive its team: one line
        print(f"error: {error}", file=sys.stderr)
        return 2
    factories = {team: checkpoint_policy_factory(drivers[team], f"{drivers[team].info['algorithm']} "
                                                                f"{Path(path).name}")
                 for team, path in paths.items()}
    teammates_factory = factories.pop(args.human_team) if teammates_path is not None else None
    return tank_play.main([*_tank_argv(drivers[teams[0]]), *mode_argv, *tank_options], policy_factories=factories,
                          teammates_factory=teammates_factory)


if __name__ == "__main__":
    sys.exit(main())
