"""What a trained scoring team reads from the stall count (rule observe_stall) beyond 1.

    python benchmark/tank_stall_reading.py [CHECKPOINT] [--episodes 100] [--seed 50000]

The reading grows by 1 every 20 steps a tank stands (docs/tank.md, "The status slot"). This plays the
checkpoint's deterministic team (default: the shipped scoring team) on the same start states twice: as it is,
and with every tank's reading held at 1 before the policy sees it. It prints the mean team return of each, and
how often a reading passes 1. A team that loses return when the reading is held at 1 uses what lies beyond it,
which is why the observation space declares the reading's real bound (max_steps / 20) instead of cutting it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from cleanrl_marl.checkpoints import load_checkpoint
from cleanrl_marl.evaluation import make_eval_env, rollout
from tank.observation import STATUS_NAMES

SHIPPED = Path(__file__).resolve().parents[1] / "cleanrl_marl" / "pretrained" / "tank_scoring_matd3.cleanrl_model"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", nargs="?", default=str(SHIPPED), help="a tank_scoring checkpoint")
    parser.add_argument("--episodes", type=int, default=100, help="episodes, one per env copy")
    parser.add_argument("--seed", type=int, default=50_000, help="seed of the first start state")
    args = parser.parse_args()
    checkpoint = load_checkpoint(args.checkpoint)
    policy = checkpoint.policy()
    for held_at_one in (False, True):
        envs = make_eval_env(checkpoint, args.episodes)
        index = envs.observation_layouts[0].slot_offset("status") + STATUS_NAMES.index("stalled")
        readings = []

        def team(observations, held_at_one=held_at_one, readings=readings, index=index):
            readings.append(np.concatenate([o[:, index] for o in observations]))
            if held_at_one:
                observations = [o.copy() for o in observations]
                for o in observations:
                    np.minimum(o[:, index], 1.0, out=o[:, index])
            return policy(observations)

        stats = rollout(team, envs, seed=args.seed)
        envs.close()
        seen = np.concatenate(readings)
        print(f"{'held at 1' if held_at_one else 'as it is':>9}: team return {stats.team_return.mean():7.2f} "
              f"(sd {stats.team_return.std():6.2f}), readings above 1: {np.mean(seen > 1):6.2%}, "
              f"largest {seen.max():5.2f}")


if __name__ == "__main__":
    main()
