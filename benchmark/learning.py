"""Learning benchmark: every algorithm on every MPE task over several seeds, against a random policy.

    python benchmark/learning.py --fraction 0.1 --seeds 1 2 3 --jobs 2
    python benchmark/learning.py --fraction 1.0 --seeds 1 2 3 4 5 --jobs 2     # the paper's budget

``--fraction`` scales the paper's budget (60,000 episodes of 25 steps = 1.5M env steps; warm-up
and update schedule unchanged). Each run is the script itself, as a user runs it, with its
defaults. The table reports, per algorithm and task: the final mean team return (the mean of
the last 1000 training episodes of each seed, then the mean over seeds with a 95% t-interval),
wall time and SPS per run. A uniformly random policy over 1000 episodes is the floor.
The table is printed and written to ``benchmark/results/learning_{fraction}.md`` (not tracked:
the figures that count are copied into docs/results.md with their command).
"""

from __future__ import annotations

import argparse
import itertools
import re
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from scipy import stats
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from cleanrl_marl.envs import make_env

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmark" / "results"
SCRIPTS = ["maddpg", "matd3", "m2atd3", "mastd3"]
TASKS = ["simple_spread", "simple_speaker_listener"]
PAPER_STEPS = 60_000 * 25
LAST_EPISODES = 1000


def run_one(script: str, task: str, seed: int, steps: int, num_envs: int, extra: list[str]) -> dict:
    # one folder per configuration, so that benchmarks running side by side never share one
    tag = "_".join([str(steps), *extra]).replace("-", "")
    workdir = RESULTS / "raw" / f"{task}__{script}__{seed}__{tag}"
    workdir.mkdir(parents=True, exist_ok=True)
    command = [sys.executable, str(ROOT / "cleanrl_marl" / f"{script}.py"), "--env", task, "--seed", str(seed),
               "--total-timesteps", str(steps), "--num-envs", str(num_envs), "--eval-interval", "0",
               "--log-interval", str(steps), *extra]
    start = time.perf_counter()
    out = subprocess.run(command, cwd=workdir, capture_output=True, text=True, check=True).stdout
    wall = time.perf_counter() - start
    run_dir = max((workdir / "runs").iterdir(), key=lambda p: p.stat().st_mtime)
    events = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    events.Reload()
    # each logged value is the mean of the episodes that ended at one step (one per env copy)
    per_step = np.array([e.value for e in events.Scalars("charts/episodic_return")])
    final = per_step[-max(1, LAST_EPISODES // num_envs):].mean()
    sps = int(re.findall(r"SPS\s+(\d+)", out)[-1])
    print(f"  {script:7s} {task:24s} seed {seed}: final {final:8.2f}  {wall:6.0f} s  SPS {sps}", flush=True)
    return {"script": script, "task": task, "seed": seed, "final": final, "wall": wall, "sps": sps}


def random_policy_return(task: str, episodes: int = LAST_EPISODES, seed: int = 0) -> float:
    envs = make_env(task, num_envs=50, seed=seed)
    rng = np.random.default_rng(seed)
    returns: list[float] = []
    while len(returns) < episodes:
        actions = [rng.uniform(low, high, size=(envs.num_envs, low.shape[0])).astype(np.float32)
                   for low, high in zip(envs.action_lows, envs.action_highs)]
        _, _, _, _, infos = envs.step(actions)
        if "episodes" in infos:
            returns.extend(infos["episodes"].team_return.tolist())
    return float(np.mean(returns[:episodes]))


def mean_ci(values: list[float]) -> tuple[float, float]:
    values = np.asarray(values, dtype=np.float64)
    if len(values) < 2:
        return float(values.mean()), float("nan")
    half_width = stats.t.ppf(0.975, len(values) - 1) * values.std(ddof=1) / np.sqrt(len(values))
    return float(values.mean()), float(half_width)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fraction", type=float, default=0.1, help="fraction of the paper's 1.5M env steps")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--scripts", nargs="+", default=SCRIPTS)
    parser.add_argument("--tasks", nargs="+", default=TASKS)
    parser.add_argument("--jobs", type=int, default=2, help="runs at the same time")
    parser.add_argument("--num-envs", type=int, default=8, help="env copies of every run")
    parser.add_argument("--extra", nargs=argparse.REMAINDER, default=[], help="arguments passed to every script")
    args = parser.parse_args()
    steps = int(PAPER_STEPS * args.fraction)
    print(f"{steps:,} env steps per run ({args.fraction:g} of the paper's budget), seeds {args.seeds}")
    combos = list(itertools.product(args.scripts, args.tasks, args.seeds))
    with ThreadPoolExecutor(args.jobs) as pool:
        results = list(pool.map(lambda c: run_one(*c, steps, args.num_envs, args.extra), combos))

    lines = [f"Budget: {steps:,} env steps per run ({args.fraction:g} x the paper's 60,000 episodes of 25 steps), "
             f"seeds {args.seeds}, {args.jobs} runs at a time on this machine. Final return: mean team return of "
             f"the last {LAST_EPISODES} training episodes, mean over seeds +- 95% CI (t).", "",
             "| task | algorithm | final return | wall s / run | SPS |", "|---|---|---|---|---|"]
    for task in args.tasks:
        floor = random_policy_return(task)
        lines.append(f"| {task} | random policy | {floor:.2f} | - | - |")
        for script in args.scripts:
            rows = [r for r in results if r["script"] == script and r["task"] == task]
            mean, half = mean_ci([r["final"] for r in rows])
            lines.append(f"| {task} | {script} | {mean:.2f} +- {half:.2f} | {np.mean([r['wall'] for r in rows]):.0f} "
                         f"| {np.mean([r['sps'] for r in rows]):.0f} |")
    table = "\n".join(lines)
    print("\n" + table)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"learning_{args.fraction:g}.md").write_text(table + "\n")


if __name__ == "__main__":
    main()
