"""Tank training cost: one update per script at batch 512, and where a run's time goes.

    python benchmark/tank_training_speed.py                 # update ms, 1 and 2 threads, every script
    python benchmark/tank_training_speed.py --profile       # + the split of a 20,000-step MATD3 run

1. Update time: each script's ``update`` on one batch of 512 tank_scoring transitions (the
   paper's network, 3 tanks), interleaved over the scripts and thread counts in this process,
   so the ratios share the machine's noise. Median of ``--repeats`` x 10 updates.
2. ``--profile``: ``cProfile`` of ``matd3.py --env tank_scoring --total-timesteps 20000`` (warm-up
   5,000 steps, evaluations every 5,000) with the defaults, split into the env (``VecEnv.step``),
   the updates (``update``), the replay buffer (``add`` + ``sample``), the evaluations (``rollout``)
   and the rest (action inference, logging, set-up). cProfile adds overhead to the Python-heavy
   parts (the env), so the split is approximate.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import importlib
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from cleanrl_marl.envs import TANK_TRAIN_DEFAULTS, make_env

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ["maddpg", "matd3", "m2atd3", "mastd3", "mathd3"]


def build_learner(script, envs):
    """The script's networks for tank_scoring, the way its main block builds them."""
    args = script.Args(**TANK_TRAIN_DEFAULTS)
    n, layouts, joint_action = envs.num_agents, envs.observation_layouts, sum(envs.action_sizes)
    actors = [script.Actor(envs.observation_sizes[j], envs.action_sizes[j], args.hidden_dim, layouts[j],
                           args.encoder_width) for j in range(n)]
    critic_names = [field.name for field in dataclasses.fields(script.Networks)
                    if field.name.startswith("qf") and not field.name.endswith("_target")]  # qf, or qf1 qf2 (qf3)
    critics = {name: script.Critics(n, envs.observation_sizes, joint_action, args.hidden_dim, layouts[0],
                                    args.encoder_width) for name in critic_names}
    nets = script.Networks(
        actors=actors, target_actors=copy.deepcopy(actors), **critics,
        **{f"{name}_target": copy.deepcopy(critic) for name, critic in critics.items()},
        actor_optimizer=torch.optim.Adam([p for a in actors for p in a.parameters()], lr=args.actor_learning_rate),
        q_optimizer=torch.optim.Adam([p for c in critics.values() for p in c.parameters()], lr=args.critic_learning_rate),
    )
    return args, nets


def time_updates(repeats: int) -> None:
    envs = make_env("tank_scoring", 8)
    generator = torch.Generator().manual_seed(0)
    joint_obs = sum(envs.observation_sizes)
    batch = ((torch.rand(512, joint_obs, generator=generator) < 0.1).float(),
             (torch.rand(512, joint_obs, generator=generator) < 0.1).float(),
             torch.rand(512, 9, generator=generator) * 2 - 1, torch.randn(3, 512) * 0.1, torch.zeros(3, 512))
    learners = {name: (importlib.import_module(f"cleanrl_marl.{name}"),) for name in SCRIPTS}
    learners = {name: (script, *build_learner(script, envs)) for name, (script,) in learners.items()}
    times: dict[tuple[str, int], list[float]] = {}
    for _ in range(repeats):
        for threads in (1, 2):
            torch.set_num_threads(threads)
            for name, (script, args, nets) in learners.items():
                slices = script.slices_of(envs.observation_sizes), script.slices_of(envs.action_sizes)
                script.update(batch, nets, *slices, args, 0)  # warm
                start = time.perf_counter()
                for k in range(10):
                    script.update(batch, nets, *slices, args, k)
                times.setdefault((name, threads), []).append((time.perf_counter() - start) / 10)
    print("\n## One update of the 3 tanks' actors and critics, batch 512, tank_scoring\n")
    print("| script | 1 thread ms | 2 threads ms | / MATD3 (2 threads) |")
    print("|---|---|---|---|")
    base = np.median(times[("matd3", 2)])
    for name in SCRIPTS:
        one, two = np.median(times[(name, 1)]) * 1e3, np.median(times[(name, 2)]) * 1e3
        print(f"| {name} | {one:.0f} | {two:.0f} | {two / 1e3 / base:.2f} |")


def profile_run() -> None:
    with tempfile.TemporaryDirectory() as folder:
        profile_path = Path(folder) / "run.prof"
        command = [sys.executable, "-m", "cProfile", "-o", str(profile_path), str(ROOT / "cleanrl_marl" / "matd3.py"),
                   "--env", "tank_scoring", "--total-timesteps", "20000", "--log-interval", "20000"]
        start = time.perf_counter()
        subprocess.run(command, cwd=folder, check=True, capture_output=True)
        wall = time.perf_counter() - start
        stats = pstats.Stats(str(profile_path))
    cumulative = {}
    for (filename, _, function), (_, _, _, total, _) in stats.stats.items():
        key = (Path(filename).name, function)
        cumulative[key] = max(cumulative.get(key, 0.0), total)
    parts = {
        "env (VecEnv.step)": cumulative.get(("envs.py", "step"), 0.0),
        "updates (update)": cumulative.get(("matd3.py", "update"), 0.0),
        "buffer (add + sample)": cumulative.get(("matd3.py", "add"), 0.0) + cumulative.get(("matd3.py", "sample"), 0.0),
        "evaluations (rollout)": cumulative.get(("evaluation.py", "rollout"), 0.0),
    }
    total = sum(total for (_, function), total in cumulative.items() if function == "<module>" and _ == "matd3.py")
    print(f"\n## Where a 20,000-step MATD3 tank_scoring run's time goes (cProfile; wall {wall:.0f} s)\n")
    print("| part | s | share |")
    print("|---|---|---|")
    for name, seconds in parts.items():
        print(f"| {name} | {seconds:.1f} | {seconds / total:.0%} |")
    rest = total - sum(parts.values())
    print(f"| rest (action inference, logging, set-up) | {rest:.1f} | {rest / total:.0%} |")
    print("\nThe env's share is counted again inside the evaluations' own steps; rollout's time includes them.")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--profile", action="store_true", help="also profile a 20,000-step MATD3 run")
    args = parser.parse_args()
    time_updates(args.repeats)
    if args.profile:
        profile_run()


if __name__ == "__main__":
    main()
