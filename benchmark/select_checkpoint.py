"""Pick the checkpoint of a tank battle run that wins most against its opponents, on start states of its own.

    python benchmark/select_checkpoint.py RUN_DIR [--opponent bot:hard [bot:rush ...]] [--episodes 50] \
        [--seed 30000] [--from-step 60000]

A run made with ``--checkpoint-interval N --save-model`` keeps a checkpoint every N steps in
``RUN_DIR/checkpoints/step_*.cleanrl_model``. A battle run's win rate swings from one checkpoint
to the next, so its final team is a draw from that swing; this script plays each checkpoint from
``--from-step`` on (``--episodes`` games, seeds from ``--seed``, the checkpoint's deterministic team
as red, on its training map) and prints each one's wins, draws and losses and the pick: the most
wins, of equal wins the later step. With several opponents each checkpoint plays each of them and
the pick is the checkpoint whose weakest result is best (the most wins against the opponent it beats
least; of equal, the most wins in all, then the later step): a team for every opponent, not the one
that is best against one of them. Select on seeds that the final measure does not use, so that the
pick is not measured on the games it was chosen by.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import torch

from cleanrl_marl.checkpoints import run_checkpoints
from cleanrl_marl.evaluation import INFERENCE_THREADS, evaluate_checkpoint, outcome_counts


def pick(wins_by_step: dict[int, int | Sequence[int]]) -> int:
    """The step whose checkpoint won most; of equal wins the later one (the longer trained). With wins
    against several opponents per step, the step whose fewest wins are most, then whose total is."""

    def rank(step: int) -> tuple[int, int, int]:
        wins = wins_by_step[step]
        wins = (wins,) if isinstance(wins, int) else tuple(wins)
        return min(wins), sum(wins), step

    return max(wins_by_step, key=rank)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", help="a run folder (runs/NAME) with a checkpoints/ folder")
    parser.add_argument("--opponent", nargs="+", default=["bot:hard"],
                        help="who drives blue (an evaluation's --opponent); several: each plays every checkpoint")
    parser.add_argument("--episodes", type=int, default=50, help="games per checkpoint")
    parser.add_argument("--seed", type=int, default=30_000, help="seed of the first game (the others follow)")
    parser.add_argument("--from-step", type=int, default=60_000, help="the earliest checkpoint to consider")
    args = parser.parse_args(argv)
    torch.set_num_threads(INFERENCE_THREADS)
    wins_by_step = {}
    paths = dict(run_checkpoints(args.run_dir, args.from_step))
    for step, path in paths.items():
        wins_by_step[step] = []
        for opponent in args.opponent:
            counts = outcome_counts(evaluate_checkpoint(path, args.episodes, args.seed, opponent=opponent).outcomes)
            if counts is None:
                parser.error(f"{path}: not a battle checkpoint (its env reports no winner)")
            wins_by_step[step].append(counts["won"])
            print(f"step {step} against {opponent}: won {counts['won']} / drawn {counts['drawn']} / "
                  f"lost {counts['lost']}", flush=True)
    best = pick(wins_by_step)
    won = ", ".join(f"{wins} against {opponent}" for wins, opponent in zip(wins_by_step[best], args.opponent))
    print(f"pick: step {best} ({won}, of {args.episodes} each): {paths[best]}")


if __name__ == "__main__":
    main()
