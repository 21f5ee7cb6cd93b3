"""Learning benchmark: every algorithm on every MPE task over several seeds, against a random policy.

    python benchmark/learning.py --fraction 0.1 --seeds 1 2 3 --jobs 2
    python benchmark/learning.py --fraction 1.0 --seeds 1 2 3 4 5 --jobs 2     # the paper's budget

``--fraction`` scales the paper's budget (60,000 episodes of 25 steps = 1.5M env steps; warm-up
and update schedule unchanged). Each run is the script itself, as a user runs it, with its
defaults, started by cleanrl_marl.runner: its CSV summary goes to
``benchmark/summaries/learning_{fraction}/`` (committed; a rerun skips the runs found there), its
event files to ``benchmark/results/scratch/``. The table reports, per algorithm and task: the final
mean team return (the mean of the last 1000 training episodes of each seed, then the mean over
seeds with a 95% t-interval), wall time and SPS per run, and the Fig. 6 claims judged by Welch's
t-test. A uniformly random policy over 1000 episodes is the floor. The table is printed and
written to ``benchmark/results/learning_{fraction}.md`` (not tracked), the curves to
``benchmark/figures/learning_{fraction}.png`` and ``.svg``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from cleanrl_marl import plots, runner
from cleanrl_marl.run_statistics import mean_ci
from cleanrl_marl.summaries import RunSummary, read_summary
from cleanrl_marl.envs import make_env

ROOT = Path(__file__).resolve().parents[1]
SUMMARIES = ROOT / "benchmark" / "summaries"
SCRATCH = ROOT / "benchmark" / "results" / "scratch"
RESULTS = ROOT / "benchmark" / "results"
FIGURES = ROOT / "benchmark" / "figures"
TASKS = ["simple_spread", "simple_speaker_listener"]
PAPER_STEPS = 60_000 * 25
FIGURE = plots.FIGURES["fig6"]  # training return, the last 1000 episodes, the paper's claims


def random_policy_return(task: str, episodes: int = FIGURE.episodes, seed: int = 0) -> float:
    """The mean team return of uniformly random actions over ``episodes`` episodes."""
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


def table(summaries: list[RunSummary], tasks: list[str], floors: dict[str, float]) -> list[str]:
    """Markdown rows: the random floor, then each algorithm's final return, wall time and SPS per run."""
    lines = ["| task | algorithm | final return | wall s / run | SPS |", "|---|---|---|---|---|"]
    for task in tasks:
        lines.append(f"| {task} | random policy | {floors[task]:.2f} | - | - |")
        task_runs = [s for s in summaries if s.field("env") == task]
        for label, runs in plots.group(task_runs, ["algorithm"]).items():
            mean, half = mean_ci([plots.final_value(r, FIGURE.final_key, FIGURE.episodes) for r in runs])
            wall = np.mean([r.wall_seconds_per_run() for r in runs])  # a packed process shared among its seeds
            sps = np.mean([r.curve("charts/SPS").values[-1] for r in runs])
            lines.append(f"| {task} | {label} | {mean:.2f} +- {half:.2f} | {wall:.0f} | {sps:.0f} |")
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fraction", type=float, default=0.1, help="fraction of the paper's 1.5M env steps")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--scripts", nargs="+", default=list(runner.ALGORITHMS), choices=runner.ALGORITHMS)
    parser.add_argument("--tasks", nargs="+", default=TASKS)
    parser.add_argument("--jobs", type=int, default=2, help="runs at the same time")
    parser.add_argument("--num-envs", type=int, default=8, help="env copies of every run")
    parser.add_argument("--experiment", default=None,
                        help="the summaries' folder name (default learning_{fraction}); another one for other --extra")
    parser.add_argument("--extra", nargs=argparse.REMAINDER, default=[], help="arguments passed to every script")
    args = parser.parse_args()
    steps = int(PAPER_STEPS * args.fraction)
    experiment = args.experiment or f"learning_{args.fraction:g}"
    print(f"{steps:,} env steps per run ({args.fraction:g} of the paper's budget), seeds {args.seeds}")
    script_args = ["--total-timesteps", str(steps), "--num-envs", str(args.num_envs), "--eval-interval", "0",
                   "--log-interval", str(steps), *args.extra]
    runs = runner.build_runs(experiment, args.scripts, args.tasks, args.seeds, extra_args=script_args)
    report = runner.run_experiment(runs, SUMMARIES, SCRATCH, args.jobs)
    finished = [run for run in runs if runner.summary_path(run, SUMMARIES).exists()]
    if not finished:
        print("no run finished")
        return 1
    summaries = [read_summary(runner.summary_path(run, SUMMARIES)) for run in finished]
    floors = {task: random_policy_return(task) for task in args.tasks}
    result = plots.evaluate_figure(summaries, FIGURE)

    lines = [f"Budget: {steps:,} env steps per run ({args.fraction:g} x the paper's 60,000 episodes of 25 steps), "
             f"seeds {args.seeds}, {args.jobs} runs at a time on this machine. Final return: mean team return of "
             f"the last {FIGURE.episodes} training episodes, mean over seeds +- 95% CI (t).", "",
             *table(summaries, args.tasks, floors), "", *(f"- {verdict}" for verdict in result.verdicts)]
    if report.failed:
        lines += ["", f"{len(report.failed)} run(s) failed: {', '.join(o.run.name for o in report.failed)}"]
    text = "\n".join(lines)
    print("\n" + text)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"{experiment}.md").write_text(text + "\n")
    paths = plots.draw_figure(result.bands, FIGURES / experiment, FIGURE.title, FIGURE.ylabel, floors=floors)
    print("wrote " + ", ".join(str(p) for p in paths))
    return 1 if report.failed else 0


if __name__ == "__main__":
    sys.exit(main())
