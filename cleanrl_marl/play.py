"""Play the tank game against a trained team, or let trained teams play each other.

    python -m cleanrl_marl.play pvai runs/tank_battle__m2atd3__1__1700000000/m2atd3.cleanrl_model
    python -m cleanrl_marl.play aivai RED.cleanrl_model BLUE.cleanrl_model --headless --record battle.npz
    python -m cleanrl_marl.play aivai RED.cleanrl_model --difficulty hard --headless --record vs_bot.npz
    python -m cleanrl_marl.play aivai runs/tank_scoring__matd3__1__1700000000/matd3.cleanrl_model   # watch
    python -m cleanrl_marl.play aivai --pretrained scoring          # watch the team that ships with the project
    python -m cleanrl_marl.play pvai                                # you against the battle team that ships

``pvai``: you (WASD + SPACE, ``--human-team``, blue by default) against the checkpoint's team in a
window; without a checkpoint, against the battle team that ships with the project. ``aivai``: the first checkpoint drives red, the second (if given) blue, else the scripted
bot (``--difficulty``) does. Any other option goes to ``python -m tank.play`` (``--seed``,
``--record``, ``--fps``, ``--max-steps``, ...). The task and scenario are the checkpoint's, and
the paper's action mask is applied when the checkpoint was trained with it.

This is the torch side of the tank play tool: ``tank`` itself never imports torch. A checkpoint's
actors are loaded with :func:`cleanrl_marl.evaluation.load_checkpoint` (no pickled code runs).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch

from cleanrl_marl.envs import REGISTRY
from cleanrl_marl.evaluation import INFERENCE_THREADS, Checkpoint, load_checkpoint

TASKS = {"tank_scoring": "scoring", "tank_battle": "battle"}
TEAMS = ("red", "blue")
PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
# the trained teams that ship with the project (how each was trained and how strong it is: README.md)
PRETRAINED = {"scoring": "tank_scoring_matd3.cleanrl_model", "battle": "tank_battle_matd3.cleanrl_model"}


def pretrained_path(name: str) -> Path:
    """The shipped checkpoint called ``name`` (a key of :data:`PRETRAINED`)."""
    if name not in PRETRAINED:
        raise ValueError(f"--pretrained {name!r}: the project ships {', '.join(sorted(PRETRAINED))}")
    return PRETRAINED_DIR / PRETRAINED[name]


def checkpoint_policy_factory(checkpoint: Checkpoint, name: str = "checkpoint") -> Callable[[str, Any, Any], Any]:
    """A tank.play policy factory: tank k of a team is driven by the checkpoint's actor k.

    Observations are team-relative (friendly units first) and, on tank_battle, blue's are mirrored
    (``--mirror-blue``), so a team trained as red drives blue.
    ``name`` is what the window's legend and the records call this driver.
    """

    def factory(agent: str, observation_space: Any, action_space: Any) -> Callable[[np.ndarray], np.ndarray]:
        index = int(agent.rsplit("_", 1)[1])
        if index >= len(checkpoint.actors):
            raise ValueError(f"{agent}: the checkpoint has {len(checkpoint.actors)} actors ({checkpoint.agents})")
        if observation_space.shape != (checkpoint.info["observation_sizes"][index],):
            raise ValueError(f"{agent}: observation size {observation_space.shape} differs from the checkpoint's "
                             f"{checkpoint.info['observation_sizes'][index]}: another scenario?")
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
    env_id = checkpoint.args["env"]
    if env_id not in TASKS:
        raise SystemExit(f"error: the checkpoint was trained on {env_id!r}; play needs one of {sorted(TASKS)}")
    argv = ["--task", TASKS[env_id]]
    if checkpoint.args.get("scenario"):
        argv += ["--scenario", checkpoint.args["scenario"]]
    if checkpoint.args.get("max_cycles"):
        argv += ["--max-steps", str(checkpoint.args["max_cycles"])]
    if checkpoint.args.get("action_mask", True):
        argv.append("--action-mask")
    if REGISTRY[env_id].kwargs.get("mirror_blue"):  # blue numbered (and, for a policy, seen) as in training
        argv.append("--mirror-blue")
    return argv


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
    parser.add_argument("--human-team", choices=TEAMS, default="blue", help="pvai: your team (default blue)")
    parser.add_argument("--torch-threads", type=int, default=INFERENCE_THREADS,
                        help=f"torch threads of the trained teams (default {INFERENCE_THREADS}: smooth beside a training run)")
    args, tank_options = parser.parse_known_args(argv)
    if args.torch_threads < 1:
        parser.error(f"--torch-threads must be at least 1, got {args.torch_threads}")
    torch.set_num_threads(args.torch_threads)
    if args.pretrained:
        try:
            args.checkpoints.insert(0, str(pretrained_path(args.pretrained)))
        except ValueError as error:
            parser.error(str(error))
    if args.mode == "pvai" and not args.checkpoints:
        args.checkpoints.append(str(pretrained_path("battle")))
    if not args.checkpoints:
        parser.error(f"{args.mode} needs a checkpoint file or --pretrained NAME ({', '.join(sorted(PRETRAINED))})")
    if len(args.checkpoints) > (1 if args.mode == "pvai" else 2):
        parser.error(f"{args.mode} takes {'one checkpoint' if args.mode == 'pvai' else 'one or two checkpoints'}, "
                     f"got {len(args.checkpoints)}")
    try:
        checkpoints = [load_checkpoint(path) for path in args.checkpoints]
    except (FileNotFoundError, ValueError) as error:
        parser.error(str(error))
    if args.mode == "pvai":
        mode_argv, teams = ["--mode", "pvb", "--human-team", args.human_team], [TEAMS[1 - TEAMS.index(args.human_team)]]
    else:
        mode_argv, teams = ["--mode", "bvb"], TEAMS[: len(checkpoints)]
    policy_factories = {
        team: checkpoint_policy_factory(checkpoint, f"{checkpoint.info['algorithm']} {Path(path).name}")
        for team, checkpoint, path in zip(teams, checkpoints, args.checkpoints)
    }
    return tank_play.main([*_tank_argv(checkpoints[0]), *mode_argv, *tank_options], policy_factories=policy_factories)


if __name__ == "__main__":
    sys.exit(main())
