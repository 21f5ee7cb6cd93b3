"""Training throughput on the paper's MPE schedule, measured as ratios within one run.

    python benchmark/training_speed.py                 # update timing + whole runs (a few minutes)
    python benchmark/training_speed.py --skip-runs     # update timing only
    python benchmark/training_speed.py --skip-runs --seeds 1 5 20 --scripts matd3
                                                       # the update's cost with 1, 5 and 20 seeds stacked
    python benchmark/training_speed.py --reference /tmp/old --scripts matd3 --configs batched:8
                                                       # whole runs against another checkout, interleaved

1. Update time: one update of every agent (critics + actors) at batch 1024 for each script on
   simple_spread, with 1 and 2 torch threads (``--threads``), in this process, alternating to share
   the noise. ``--seeds K [K ...]`` (default 1): networks of K seeds stacked on the scripts' seed
   axis (``--num-seeds K``), updated on a batch of 1024 per seed, each K in the same alternation;
   the table gives the ms per update and per seed-update, the GFLOP of one seed-update (torch's
   ``FlopCounterMode``, matmuls, averaged over a critics-only and a critics + actors update) and
   the GFLOP/s reached, so one run shows how an update's cost grows with the seeds stacked.
2. Whole runs: each script as a subprocess on simple_spread for ``--steps`` env steps with the
   paper's schedule (25,600 warm-up steps, an update every 100 env steps), for the env backends
   and copy counts given; the scripts' own SPS (env steps / wall second, warm-up included) is read
   from their last progress line. With ``--reference CHECKOUT`` every run is repeated with that
   checkout's scripts and package (e.g. ``git worktree add /tmp/old <rev>``), alternating, and the
   table gives the ratio new / reference of the wall times.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

from cleanrl_marl.envs import make_env

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tank_training_speed import make_learner, update_gflop  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ["maddpg", "matd3", "m2atd3", "mastd3"]
BATCH_SIZE = 1024  # per seed, the MPE default


def random_batch(seeds: int, batch_size: int, joint_obs: int, joint_action: int, n_agents: int) -> tuple:
    """Random transitions laid out as `SeedReplayBuffers.sample` gives them: obs and next_obs (seeds, B, joint_obs),
    actions in [-1, 1] (seeds, B, joint_action), rewards and terminations (seeds, n_agents, B)."""
    return (torch.randn(seeds, batch_size, joint_obs), torch.randn(seeds, batch_size, joint_obs),
            torch.rand(seeds, batch_size, joint_action) * 2 - 1, torch.randn(seeds, n_agents, batch_size),
            torch.zeros(seeds, n_agents, batch_size))


def time_updates(scripts=SCRIPTS, seed_counts=(1,), threads_options=(1, 2), repeats=5, updates=40) -> dict:
    """Median seconds of one update of every agent of K stacked seeds, per (script, K, threads), timed in turns."""
    envs = make_env("simple_spread", 8)
    learners, batches = {}, {}
    for seeds in seed_counts:
        batches[seeds] = random_batch(seeds, BATCH_SIZE, sum(envs.observation_sizes), sum(envs.action_sizes),
                                      envs.num_agents)
        for name in scripts:
            script = importlib.import_module(f"cleanrl_marl.{name}")
            generators = script.seed_generators(range(1, seeds + 1))  # seeds 1..K, as `--num-seeds K` draws them
            learners[(name, seeds)] = make_learner(script, envs, "simple_spread", generators)
    envs.close()
    gflop = {key: update_gflop(learner, batches[key[1]]) for key, learner in learners.items()}  # all K seeds'
    results = {}
    for _ in range(repeats):
        for threads in threads_options:
            torch.set_num_threads(threads)
            for (name, seeds), learner in learners.items():
                start = time.perf_counter()
                for k in range(updates):
                    learner.update(batches[seeds], k)
                elapsed = (time.perf_counter() - start) / updates
                results.setdefault((name, seeds, threads), []).append(elapsed)
    print(f"\n## One update of all {envs.num_agents} agents of every seed, batch {BATCH_SIZE} per seed "
          f"(median of {repeats} x {updates} updates)\n")
    print("`GFLOP per seed`: the update's matmul FLOPs (FlopCounterMode, averaged over a critics-only and a critics "
          "+ actors update) over its seeds; `ms / seed`: its time over its seeds; `GFLOP/s`: all its seeds' FLOPs "
          "over its time.\n")
    columns = [f"{t} thread(s) {part}" for t in threads_options for part in ("ms", "ms / seed", "GFLOP/s")]
    print("| script | seeds | GFLOP per seed | " + " | ".join(columns)
          + f" | ratio {threads_options[-1]}/{threads_options[0]} |")
    print("|---|---|---|" + "---|" * (len(columns) + 1))
    for name in scripts:
        for seeds in seed_counts:
            medians = [np.median(results[(name, seeds, t)]) for t in threads_options]
            cells = [f"{m * 1e3:.1f} | {m * 1e3 / seeds:.2f} | {gflop[(name, seeds)] / m:.1f}" for m in medians]
            print(f"| {name} | {seeds} | {gflop[(name, seeds)] / seeds:.3f} | " + " | ".join(cells)
                  + f" | {medians[-1] / medians[0]:.2f} |")
    return results


def whole_run(script, steps, num_envs, backend, threads, root=ROOT):
    command = [
        sys.executable, str(root / "cleanrl_marl" / f"{script}.py"), "--env", "simple_spread",
        "--total-timesteps", str(steps), "--num-envs", str(num_envs), "--mpe-backend", backend,
        "--torch-threads", str(threads), "--eval-interval", "0", "--log-interval", str(steps),
    ]
    start = time.perf_counter()
    environment = {**os.environ, "PYTHONPATH": str(root)}  # that checkout's cleanrl_marl package
    out = subprocess.run(command, capture_output=True, text=True, cwd="/tmp", check=True, env=environment).stdout
    wall = time.perf_counter() - start
    sps = int(re.findall(r"SPS\s+(\d+)", out)[-1])
    final_return = float(re.findall(r"return\(last 100 ep\)\s+(-?[\d.]+)", out)[-1])
    return sps, wall, final_return


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=150_000, help="env steps of each whole run")
    parser.add_argument("--skip-runs", action="store_true", help="only time the updates")
    parser.add_argument("--reference", type=Path, help="another checkout whose scripts run alternately, for ratios")
    parser.add_argument("--scripts", nargs="+", default=SCRIPTS, help="the scripts of both parts")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1], metavar="K",
                        help="seed counts stacked in the update timing (the scripts' --num-seeds)")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2],
                        help="torch thread counts of the update timing")
    parser.add_argument("--repeats", type=int, default=5, help="turns of the update timing (its median)")
    parser.add_argument("--updates", type=int, default=40, help="updates timed at each turn")
    parser.add_argument("--configs", nargs="+", default=["batched:8", "batched:1", "mpe2:8", "mpe2:1"],
                        help="backend:num_envs pairs for the whole runs")
    args = parser.parse_args()
    for flag in ("seeds", "threads"):
        if min(getattr(args, flag)) < 1:
            parser.error(f"--{flag}: every count must be at least 1, got {min(getattr(args, flag))}")
    for flag in ("repeats", "updates"):
        if getattr(args, flag) < 1:
            parser.error(f"--{flag}: must be at least 1, got {getattr(args, flag)}")
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads available")
    time_updates(args.scripts, args.seeds, args.threads, args.repeats, args.updates)
    if args.skip_runs:
        return
    print(f"\n## Whole runs on simple_spread, {args.steps:,} env steps (warm-up 25,600 included), 1 torch thread\n")
    print("| script | backend | num_envs | SPS | wall s | return (last 100 ep) |"
          + (" reference wall s | ratio | reference return |" if args.reference else ""))
    print("|---|---|---|---|---|---|" + ("---|---|---|" if args.reference else ""))
    for config in args.configs:
        backend, num_envs = config.split(":")
        for script in args.scripts:
            sps, wall, final = whole_run(script, args.steps, int(num_envs), backend, threads=1)
            row = f"| {script} | {backend} | {num_envs} | {sps} | {wall:.1f} | {final:.2f} |"
            if args.reference:  # same seed, same schedule: the returns must agree too
                _, reference_wall, reference_final = whole_run(script, args.steps, int(num_envs), backend, 1,
                                                               root=args.reference)
                row += f" {reference_wall:.1f} | {wall / reference_wall:.2f} | {reference_final:.2f} |"
            print(row, flush=True)


if __name__ == "__main__":
    main()
