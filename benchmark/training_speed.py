"""Training throughput on the paper's MPE schedule, measured as ratios within one run.

    python benchmark/training_speed.py                 # update timing + whole runs (a few minutes)
    python benchmark/training_speed.py --skip-runs     # update timing only
    python benchmark/training_speed.py --reference /tmp/old --scripts matd3 --configs batched:8
                                                       # whole runs against another checkout, interleaved

1. Update time: one update of every agent (critics + actors) at batch 1024 for each script on
   simple_spread, with 1 and 2 torch threads, in this process, alternating to share the noise.
2. Whole runs: each script as a subprocess on simple_spread for ``--steps`` env steps with the
   paper's schedule (25,600 warm-up steps, an update every 100 env steps), for the env backends
   and copy counts given; the scripts' own SPS (env steps / wall second, warm-up included) is read
   from their last progress line. With ``--reference CHECKOUT`` every run is repeated with that
   checkout's scripts and package (e.g. ``git worktree add /tmp/old <rev>``), alternating, and the
   table gives the ratio new / reference of the wall times.
"""

from __future__ import annotations

import argparse
import copy
import importlib
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ["maddpg", "matd3", "m2atd3", "mastd3"]


def build_learner(script, obs_sizes, action_sizes, batch_size):
    """Networks and optimizers the way the scripts build them, for timing `script.update`."""
    args = script.Args(batch_size=batch_size)
    n = len(obs_sizes)
    actors = [script.Actor(o, a, args.hidden_dim) for o, a in zip(obs_sizes, action_sizes)]
    twin = hasattr(args, "policy_frequency")
    critics = [script.Critics(n, obs_sizes, sum(action_sizes), args.hidden_dim) for _ in range(2 if twin else 1)]
    nets = script.Networks(
        actors, copy.deepcopy(actors), *critics, *copy.deepcopy(critics),
        actor_optimizer=torch.optim.Adam([p for a in actors for p in a.parameters()], lr=args.actor_learning_rate),
        q_optimizer=torch.optim.Adam([p for c in critics for p in c.parameters()], lr=args.critic_learning_rate),
    )
    return args, nets


def time_updates(threads_options=(1, 2), repeats=5, updates=40):
    obs_sizes, action_sizes, batch = [18, 18, 18], [5, 5, 5], 1024
    results = {}
    learners = {}
    for name in SCRIPTS:
        script = importlib.import_module(f"cleanrl_marl.{name}")
        learners[name] = (script, *build_learner(script, obs_sizes, action_sizes, batch))
    batch_tensors = (
        torch.randn(batch, 54), torch.randn(batch, 54), torch.rand(batch, 15) * 2 - 1,
        torch.randn(3, batch), torch.zeros(3, batch),
    )
    for _ in range(repeats):
        for threads in threads_options:
            torch.set_num_threads(threads)
            for name, (script, args, nets) in learners.items():
                slices_o, slices_a = script.slices_of(obs_sizes), script.slices_of(action_sizes)
                start = time.perf_counter()
                for k in range(updates):
                    script.update(batch_tensors, nets, slices_o, slices_a, args, k)
                elapsed = (time.perf_counter() - start) / updates
                results.setdefault((name, threads), []).append(elapsed)
    print("\n## One update of all 3 agents, batch 1024 (median of %d x %d updates)\n" % (repeats, updates))
    print("| script | " + " | ".join(f"{t} thread(s) ms" for t in threads_options) + " | ratio 2/1 |")
    print("|---|" + "---|" * (len(threads_options) + 1))
    for name in SCRIPTS:
        medians = [np.median(results[(name, t)]) * 1e3 for t in threads_options]
        ratio = medians[-1] / medians[0]
        print(f"| {name} | " + " | ".join(f"{m:.1f}" for m in medians) + f" | {ratio:.2f} |")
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
    parser.add_argument("--scripts", nargs="+", default=SCRIPTS)
    parser.add_argument("--configs", nargs="+", default=["batched:8", "batched:1", "mpe2:8", "mpe2:1"],
                        help="backend:num_envs pairs for the whole runs")
    args = parser.parse_args()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads available")
    time_updates()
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
