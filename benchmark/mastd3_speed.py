"""MASTD3's update time against MATD3's, as a ratio measured in one process (docs/mastd3.md#speed).

    python benchmark/mastd3_speed.py                            # MATD3 and MASTD3 update ms, the ratio
    python benchmark/mastd3_speed.py --compare /tmp/old_mastd3.py   # also time another mastd3.py (before/after)
    python benchmark/mastd3_speed.py --profile                  # torch.profiler table of one MASTD3 update

One update of every agent (twin critics, and the actors and targets every 2nd call, as in a run)
on simple_spread's sizes (3 agents, observations 18, actions 5), batch 1024, K = 50 candidates,
hidden 64, 1 torch thread. The scripts are timed in turns (round-robin, several rounds) so that
the machine's noise hits them alike; the median round is reported. The full-run estimate adds the
non-update time of a run (env steps, acting, buffer) measured with ``--overhead-seconds``.
"""

from __future__ import annotations

import argparse
import copy
import importlib
import importlib.util
import time
from pathlib import Path

import numpy as np
import torch

OBS_SIZES, ACTION_SIZES, BATCH = [18, 18, 18], [5, 5, 5], 1024
FULL_RUN_UPDATES = 14_745  # (1.5M - 25,600 warm-up steps) / an update every 100 env steps


def load_script(name_or_path: str):
    """A script module by name (``matd3``) or by file path (an older copy, to compare against)."""
    if name_or_path.endswith(".py"):
        spec = importlib.util.spec_from_file_location(Path(name_or_path).stem + "_compared", name_or_path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    return importlib.import_module(f"cleanrl_marl.{name_or_path}")


def build(script):
    """Args, Networks and the seed's generators the way the script's main builds them (MPE: no encoder, one seed)."""
    torch.manual_seed(0)
    args = script.Args(batch_size=BATCH)
    n = len(OBS_SIZES)
    actors = [script.Actor(o, a, args.hidden_dim) for o, a in zip(OBS_SIZES, ACTION_SIZES)]
    critics = [script.Critics(n, OBS_SIZES, sum(ACTION_SIZES), args.hidden_dim) for _ in range(2)]
    nets = script.Networks(
        actors, copy.deepcopy(actors), *critics, *copy.deepcopy(critics),
        torch.optim.Adam([p for a in actors for p in a.parameters()], lr=args.actor_learning_rate),
        torch.optim.Adam([p for c in critics for p in c.parameters()], lr=args.critic_learning_rate),
    )
    return args, nets, script.seed_generators([0])


def batch_tensors():
    """A batch of one seed, (seeds, B, ...) as `SeedReplayBuffers.sample` makes it."""
    g = torch.Generator().manual_seed(0)
    joint_obs, joint_actions = sum(OBS_SIZES), sum(ACTION_SIZES)
    return (torch.randn(1, BATCH, joint_obs, generator=g), torch.randn(1, BATCH, joint_obs, generator=g),
            torch.rand(1, BATCH, joint_actions, generator=g) * 2 - 1, torch.randn(1, 3, BATCH, generator=g),
            torch.zeros(1, 3, BATCH))


def time_updates(labels_and_scripts, rounds: int, updates: int) -> dict[str, list[float]]:
    """Seconds per update, one value per round, for each script."""
    learners = {label: (script, *build(script)) for label, script in labels_and_scripts}
    batch = batch_tensors()
    slices = {label: (s.slices_of(OBS_SIZES), s.slices_of(ACTION_SIZES)) for label, (s, *_) in learners.items()}
    for label, (script, args, nets, generators) in learners.items():  # warm-up: allocator, lazy init
        for k in range(4):
            script.update(batch, nets, *slices[label], args, k, generators)
    times: dict[str, list[float]] = {label: [] for label in learners}
    for _ in range(rounds):
        for label, (script, args, nets, generators) in learners.items():
            start = time.perf_counter()
            for k in range(updates):
                script.update(batch, nets, *slices[label], args, k, generators)
            times[label].append((time.perf_counter() - start) / updates)
    return times


def profile_update(script, updates: int = 10) -> None:
    from torch.profiler import ProfilerActivity, profile

    args, nets, generators = build(script)
    batch = batch_tensors()
    slices = script.slices_of(OBS_SIZES), script.slices_of(ACTION_SIZES)
    for k in range(2):
        script.update(batch, nets, *slices, args, k, generators)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for k in range(updates):
            script.update(batch, nets, *slices, args, k, generators)
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=20))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7, help="timing rounds (each script once per round)")
    parser.add_argument("--updates", type=int, default=10, help="updates per script per round")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (the scripts' default is 1)")
    parser.add_argument("--compare", nargs="*", default=[], help="other mastd3.py files to time beside (paths)")
    parser.add_argument("--profile", action="store_true", help="print a torch.profiler table of MASTD3's update")
    parser.add_argument("--overhead-seconds", type=float, default=120.0,
                        help="a full run's time outside the updates (env, acting, buffer), for the run estimate")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if args.profile:
        profile_update(load_script("mastd3"))
        return
    scripts = [("matd3", load_script("matd3")), ("mastd3", load_script("mastd3"))]
    scripts += [(f"mastd3 ({path})", load_script(path)) for path in args.compare]
    times = time_updates(scripts, args.rounds, args.updates)
    medians = {label: float(np.median(values)) * 1e3 for label, values in times.items()}
    print(f"One update of 3 agents, simple_spread sizes, batch {BATCH}, K=50, {args.threads} thread(s); "
          f"median of {args.rounds} rounds x {args.updates} updates\n")
    print("| script | update ms | / MATD3 | full-run estimate / MATD3's |")
    print("|---|---|---|---|")
    matd3_run = args.overhead_seconds + FULL_RUN_UPDATES * medians["matd3"] / 1e3
    for label, ms in medians.items():
        run = args.overhead_seconds + FULL_RUN_UPDATES * ms / 1e3
        print(f"| {label} | {ms:.1f} | {ms / medians['matd3']:.2f} | {run / matd3_run:.2f} |")
    print(f"\n(full-run estimate: {args.overhead_seconds:.0f} s outside updates + {FULL_RUN_UPDATES:,} updates)")


if __name__ == "__main__":
    main()
