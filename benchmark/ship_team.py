"""Make a training checkpoint into a team that ships with the project (cleanrl_marl/pretrained/).

    python benchmark/ship_team.py CHECKPOINT cleanrl_marl/pretrained/tank_battle_matd3.cleanrl_model

Keeps what playing needs and drops the rest: the actors' state dicts and the exported programs stay,
the critics', targets' and optimizers' state dicts go (they are most of a checkpoint's size). A run
made with ``--scenario`` on a copy of the shipped map gets ``scenario`` None, so the shipped team
plays wherever the package is installed; the script refuses when that copy differs from the shipped
map (map, units or rules), since the team would then be played on a game it was not trained on.
``--as-env`` ships a run of one tank id trained on another's shipped map as a team of that id (the
people's-battle teams were trained with ``--env tank_battle --scenario .../people_battle.xlsx``).
A difficulty level of ``play pvai --level`` is a people's-battle team shipped so, listed in
``cleanrl_marl.play.LEVELS`` with the league rating that placed it.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np
import torch

from cleanrl_marl.checkpoints import load_checkpoint
from cleanrl_marl.envs import tank_task


def same_game(trained_on: str, env_id: str) -> bool:
    """Whether the workbook ``trained_on`` holds the map, units and rules of the tank env ``env_id``'s shipped map."""
    from tank.env import shipped_scenario
    from tank.workbook import load_scenario

    a, b = load_scenario(trained_on), load_scenario(shipped_scenario(tank_task(env_id).scenario))
    return (np.array_equal(a.terrain, b.terrain) and a.spawns == b.spawns and a.bases == b.bases
            and a.point_candidates == b.point_candidates and a.units == b.units and a.rules == b.rules)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--as-env", help="ship the team as this tank env id, whose shipped map is the one the run "
                        "trained on with --scenario (a tank_battle run on people_battle.xlsx is a tank_people_battle team)")
    args = parser.parse_args(argv)
    info = load_checkpoint(args.checkpoint).info  # refuses what is not a cleanrl-marl checkpoint
    scenario = info["args"].get("scenario")
    env_id = args.as_env or info["args"]["env"]
    if scenario is not None:
        if tank_task(env_id) is None or not same_game(scenario, env_id):
            raise SystemExit(f"{args.checkpoint}: trained on {scenario}, which is not {env_id}'s shipped map")
        info["args"]["scenario"] = None
    elif env_id != info["args"]["env"]:
        raise SystemExit(f"{args.checkpoint}: trained on {info['args']['env']}'s own map, not {env_id}'s")
    info["args"]["env"] = env_id
    info["state_dicts"] = {"actors": info["state_dicts"]["actors"]}
    partial = args.out.with_name(args.out.name + ".partial")
    torch.save(info, partial)
    os.replace(partial, args.out)
    print(f"wrote {args.out} ({args.out.stat().st_size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
