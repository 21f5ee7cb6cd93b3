"""Make a training checkpoint into a team that ships with the project (cleanrl_marl/pretrained/).

    python benchmark/ship_team.py CHECKPOINT cleanrl_marl/pretrained/tank_battle_matd3.cleanrl_model

Keeps what playing needs and drops the rest: the actors' state dicts and the exported programs stay,
the critics', targets' and optimizers' state dicts go (they are most of a checkpoint's size). A run
made with ``--scenario`` on a copy of the shipped map gets ``scenario`` None, so the shipped team
plays wherever the package is installed; the script refuses when that copy differs from the shipped
map (map, units or rules), since the team would then be played on a game it was not trained on.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import torch

from cleanrl_marl.checkpoints import load_checkpoint

SHIPPED_MAPS = {"tank_scoring": "scoring.xlsx", "tank_battle": "battle.xlsx"}


def same_game(trained_on: str, env_id: str) -> bool:
    """Whether the workbook ``trained_on`` holds the map, units and rules of ``env_id``'s shipped map."""
    from tank.env import shipped_scenario
    from tank.workbook import load_scenario

    a, b = load_scenario(trained_on), load_scenario(shipped_scenario(SHIPPED_MAPS[env_id]))
    return ((a.terrain == b.terrain).all() and a.spawns == b.spawns and a.bases == b.bases
            and a.point_candidates == b.point_candidates and a.units == b.units and a.rules == b.rules)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("out", type=Path)
    args = parser.parse_args()
    info = load_checkpoint(args.checkpoint).info  # refuses what is not a cleanrl-marl checkpoint
    scenario = info["args"].get("scenario")
    if scenario is not None:
        env_id = info["args"]["env"]
        if env_id not in SHIPPED_MAPS or not same_game(scenario, env_id):
            raise SystemExit(f"{args.checkpoint}: trained on {scenario}, which is not {env_id}'s shipped map")
        info["args"]["scenario"] = None
    info["state_dicts"] = {"actors": info["state_dicts"]["actors"]}
    partial = args.out.with_name(args.out.name + ".partial")
    torch.save(info, partial)
    os.replace(partial, args.out)
    print(f"wrote {args.out} ({args.out.stat().st_size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
