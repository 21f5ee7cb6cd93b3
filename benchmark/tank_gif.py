"""A GIF of a trained team playing its tank task, for the docs.

    python benchmark/tank_gif.py CHECKPOINT docs/images/tank_scoring_m2atd3.gif [--steps 160] [--seed 10000]
        [--opponent bot:hard]

Plays the checkpoint's deterministic policy in its training env (the action mask as trained),
rendered with the env's ``rgb_array`` mode, and keeps the first ``--steps`` steps.
"""

from __future__ import annotations

import argparse

import torch

from cleanrl_marl.checkpoints import load_checkpoint
from cleanrl_marl.evaluation import INFERENCE_THREADS, make_eval_env, rollout, save_video


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("out")
    parser.add_argument("--steps", type=int, default=160, help="steps kept in the GIF")
    parser.add_argument("--seed", type=int, default=10_000, help="reset seed (10,000: a training run's eval start)")
    parser.add_argument("--opponent", help="tank battle: who drives blue (default: the training opponent)")
    args = parser.parse_args()
    torch.set_num_threads(INFERENCE_THREADS)
    checkpoint = load_checkpoint(args.checkpoint)
    env = make_eval_env(checkpoint, 1, render_mode="rgb_array", **({"opponent": args.opponent} if args.opponent else {}))
    frames = []
    stats = rollout(checkpoint.policy(), env, seed=args.seed, on_step=lambda envs: frames.append(envs.render()))
    save_video(frames[: args.steps + 1], args.out, fps=8)
    print(f"{args.out}: {min(len(frames), args.steps + 1)} frames; the whole episode's team return {stats.team_return[0]:.1f}")


if __name__ == "__main__":
    main()
