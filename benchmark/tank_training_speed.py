"""Tank training cost: one update per script at batch 512, and where a run's time goes.

    python benchmark/tank_training_speed.py                 # update ms, GFLOP and the matmul-rate ratio, 2 threads
    python benchmark/tank_training_speed.py --reference /tmp/old --threads 2 --repeats 7
                                                            # the same beside another checkout's scripts
    python benchmark/tank_training_speed.py --env simple_spread --threads 1 --reference /tmp/old   # MPE shapes
    python benchmark/tank_training_speed.py --profile       # + the split of a 20,000-step MATD3 run

1. Update time: each script's ``update`` of one seed (networks and batch on a seed axis of 1;
   ``benchmark/training_speed.py --seeds`` stacks more) on one batch of 512 tank_scoring
   transitions (the paper's network, 3 tanks; ``--env simple_spread``: batch 1024 of MPE's 3
   agents) sampled from the script's own replay buffer (30,000 random transitions; a reference
   checkout's scripts use its own ``buffers.py`` and ``mastd3_fast.py``, with or without the seed
   axis), and again with a new sample from the buffer for every update, as in a
   run (the ``+ sample`` columns: the buffer's share of the work counts too), interleaved
   over the scripts, the thread counts, the reference checkout's scripts (``--reference``, e.g.
   ``mkdir /tmp/old && git archive main | tar -x -C /tmp/old``) and a 2048 x 2048 float32 matmul,
   in this process, so the ratios share the machine's noise. Median of ``--repeats`` x 10 updates.
   GFLOP per update: torch's ``FlopCounterMode`` over the two kinds of update (critics only, and
   critics + actors; the policy delay alternates them), averaged. ``/ matmul``: the update's
   GFLOP/s over the matmul's, counted in the reference's FLOPs where there is a reference (fewer
   FLOPs for the same math count in the new code's favour), else in its own.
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
import functools
import importlib
import importlib.util
import inspect
import os
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from cleanrl_marl.buffers import keep_freed_memory, slices_of
from cleanrl_marl.envs import TANK_TRAIN_DEFAULTS, make_env

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ["maddpg", "matd3", "m2atd3", "mastd3", "mathd3"]


def load_module(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


REFERENCE_MODULES = ("buffers", "mastd3_fast")  # what the scripts' updates call outside their own file


@functools.cache
def reference_module(reference: Path, name: str):
    """The other checkout's ``cleanrl_marl/{name}.py``, loaded once: all its scripts share it (and its classes)."""
    return load_module(reference / "cleanrl_marl" / f"{name}.py", f"reference_{name}")


def load_script(name: str, reference: Path | None = None):
    """This checkout's script, or the one of another checkout: its own file, replay buffer (`buffers.py`, which
    lays the batch out) and `mastd3_fast.py` (where it has one), this checkout's env layer and training
    bookkeeping."""
    if reference is None:
        return importlib.import_module(f"cleanrl_marl.{name}")
    package = sys.modules["cleanrl_marl"]
    theirs = {module: reference_module(reference, module) for module in REFERENCE_MODULES
              if (reference / "cleanrl_marl" / f"{module}.py").exists()}
    own = {module: importlib.import_module(f"cleanrl_marl.{module}") for module in theirs}

    def install(modules):
        # `from cleanrl_marl.buffers import ...` reads sys.modules, `from cleanrl_marl import mastd3_fast` the package
        for module, code in modules.items():
            sys.modules[f"cleanrl_marl.{module}"] = code
            setattr(package, module, code)

    install(theirs)
    try:
        return load_module(reference / "cleanrl_marl" / f"{name}.py", f"reference_{name}")
    finally:
        install(own)


def has_seed_axis(script) -> bool:
    """Whether the script's networks, batches and buffer carry a leading seed axis (``--num-seeds``); a reference
    checkout's scripts may predate it."""
    return hasattr(script, "seed_generators")


def build_learner(script, envs, env_id: str = "tank_scoring", generators=None):
    """The script's networks for `env_id`, the way its main block builds them; with `generators` (the script's
    `seed_generators`, one per seed) stacked for that many seeds, else one seed drawn from torch's global
    generator (as a script without the seed axis draws it)."""
    args = script.Args(**TANK_TRAIN_DEFAULTS) if env_id.startswith("tank") else script.Args()
    n, layouts, joint_action = envs.num_agents, envs.observation_layouts, sum(envs.action_sizes)
    seeds = {"generators": generators} if generators else {}
    actors = [script.Actor(envs.observation_sizes[j], envs.action_sizes[j], args.hidden_dim, layouts[j],
                           args.encoder_width, **seeds) for j in range(n)]
    critic_names = [field.name for field in dataclasses.fields(script.Networks)
                    if field.name.startswith("qf") and not field.name.endswith("_target")]  # qf, or qf1 qf2 (qf3)
    critics = {name: script.Critics(n, envs.observation_sizes, joint_action, args.hidden_dim, layouts[0],
                                    args.encoder_width, **seeds) for name in critic_names}
    nets = script.Networks(
        actors=actors, target_actors=copy.deepcopy(actors), **critics,
        **{f"{name}_target": copy.deepcopy(critic) for name, critic in critics.items()},
        actor_optimizer=torch.optim.Adam([p for a in actors for p in a.parameters()], lr=args.actor_learning_rate),
        q_optimizer=torch.optim.Adam([p for c in critics.values() for p in c.parameters()], lr=args.critic_learning_rate),
    )
    return args, nets


@dataclasses.dataclass
class Learner:
    """A script's networks and what its `update` takes besides the batch."""

    script: object
    args: object
    nets: object
    slices: tuple  # (observation slices, action slices)
    generators: list | None  # one per seed of `nets`: the update's noise (None: a script without the seed axis)

    def update(self, batch, index: int):
        """One of the script's updates; `index` counts them, for a policy delay (MADDPG's update has none, nor
        does it draw noise)."""
        parameters = inspect.signature(self.script.update).parameters
        return self.script.update(batch, self.nets, *self.slices, self.args,
                                  *((index,) if "update_index" in parameters else ()),
                                  *((self.generators,) if "generators" in parameters else ()))


def make_learner(script, envs, env_id: str = "tank_scoring", generators=None) -> Learner:
    """`build_learner`'s networks with their update's inputs; the noise of a one-seed learner from seed 0's
    generator."""
    args, nets = build_learner(script, envs, env_id, generators)
    noise = (generators or script.seed_generators([0])) if has_seed_axis(script) else None
    return Learner(script, args, nets, (script.slices_of(envs.observation_sizes), script.slices_of(envs.action_sizes)),
                   noise)


def filled_buffer(script, envs, tank: bool, size: int = 30_000):
    """The script's own replay buffer (one seed's) holding `size` random transitions of `envs` (larger than the
    CPU caches): tank observations binary (10% ones) with Gaussian unit features, MPE ones Gaussian."""
    rng = np.random.default_rng(0)
    if has_seed_axis(script):
        buffer = script.SeedReplayBuffers.for_envs(size, envs, 1, "cpu")
    else:
        buffer = script.ReplayBuffer.for_envs(size, envs, "cpu")
    n, copies, joint_action = envs.num_agents, envs.num_envs, sum(envs.action_sizes)
    binary = np.zeros(sum(envs.observation_sizes), bool)  # where the image planes are in a joint row
    for agent, layout in zip(slices_of(envs.observation_sizes), envs.observation_layouts):
        if layout:
            binary[agent.start + layout.n_features : agent.stop] = True
    for _ in range(size // copies):
        obs = rng.standard_normal((copies, sum(envs.observation_sizes))).astype(np.float32)
        obs[:, binary] = rng.random((copies, int(binary.sum()))) < 0.1
        buffer.add(obs, obs, rng.uniform(-1, 1, (copies, joint_action)), rng.normal(0, 0.1, (copies, n)),
                   np.zeros((copies, n)), episode_ended=np.zeros(copies, bool))
    return buffer


def sample(script, buffer, batch_size: int, rng: np.random.Generator):
    """A batch of `filled_buffer`'s buffer as the script takes it: on a seed axis of one where it has one."""
    return buffer.sample(batch_size, [rng]) if has_seed_axis(script) else buffer.sample(batch_size, rng)


def update_gflop(learner: Learner, batch) -> float:
    """GFLOP (torch's FlopCounterMode: matmuls and convolutions) of one update of all the learner's seeds,
    averaged over a critics-only and a critics + actors update (policy delay 2)."""
    total = 0.0
    for index in (0, 1):
        counter = FlopCounterMode(display=False)
        with counter:
            learner.update(batch, index)
        total += counter.get_total_flops() / 1e9
    return total / 2


def matmul_seconds(size: int = 2048) -> float:
    a, b = torch.randn(size, size), torch.randn(size, size)
    a @ b
    start = time.perf_counter()
    for _ in range(3):
        a @ b
    return (time.perf_counter() - start) / 3


def time_updates(repeats: int, threads_options=(2,), reference: Path | None = None, scripts=SCRIPTS,
                 env_id: str = "tank_scoring") -> None:
    tank = env_id.startswith("tank")
    batch_size = 512 if tank else 1024
    envs = make_env(env_id, 8)
    trees = {"new": None} if reference is None else {"reference": reference, "new": None}
    learners, buffers = {}, {}
    for tree, path in trees.items():
        for name in scripts:
            torch.manual_seed(0)  # the same weights in both trees
            script = load_script(name, path)
            learner = make_learner(script, envs, env_id)
            if tree not in buffers:  # one per tree: the scripts of a tree share buffers.py
                buffers[tree] = filled_buffer(script, envs, tank)
            batch = sample(script, buffers[tree], batch_size, np.random.default_rng(1))  # what `update` is timed on
            learners[(tree, name)] = (learner, batch)
    gflop = {key: update_gflop(learner, batch) for key, (learner, batch) in learners.items()}
    times: dict[tuple, list[float]] = {}
    rng = np.random.default_rng(2)
    for _ in range(repeats):
        for threads in threads_options:
            torch.set_num_threads(threads)
            times.setdefault(("matmul", threads), []).append(matmul_seconds())
            for key, (learner, batch) in learners.items():
                learner.update(batch, 0)  # warm
                start = time.perf_counter()
                for k in range(10):
                    learner.update(batch, k)
                times.setdefault((*key, threads), []).append((time.perf_counter() - start) / 10)
                start = time.perf_counter()
                for k in range(10):  # as in a run: a new batch from the buffer for every update
                    learner.update(sample(learner.script, buffers[key[0]], batch_size, rng), k)
                times.setdefault((*key, threads, "sampled"), []).append((time.perf_counter() - start) / 10)
    load = os.getloadavg()
    print(f"\n## One update of all {envs.num_agents} agents' actors and critics, batch {batch_size}, {env_id}\n")
    print(f"torch {torch.__version__}; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the end; "
          f"median of {repeats} x 10 updates, interleaved\n")
    print("`ms`: the update on one sampled batch; `+ sample ms`: sampling from the buffer (30,000 transitions) and "
          "the update, as in a run.\n")
    reference_columns = (" reference GFLOP | reference ms | reference + sample ms | reference / matmul | speed-up | "
                         "speed-up with sample |") if reference else ""
    print(f"| script | threads | GFLOP | ms | + sample ms | GFLOP/s | / matmul |{reference_columns}")
    print("|---|---|---|---|---|---|---|" + ("---|---|---|---|---|---|" if reference else ""))
    for threads in threads_options:
        matmul_rate = 2 * 2048**3 / np.median(times[("matmul", threads)]) / 1e9
        for name in scripts:
            seconds = np.median(times[("new", name, threads)])
            sampled = np.median(times[("new", name, threads, "sampled")])
            counted = gflop[("reference", name)] if reference else gflop[("new", name)]
            row = (f"| {name} | {threads} | {gflop[('new', name)]:.2f} | {seconds * 1e3:.1f} | {sampled * 1e3:.1f} | "
                   f"{counted / seconds:.0f} | {counted / seconds / matmul_rate:.2f} |")
            if reference:
                old = np.median(times[("reference", name, threads)])
                old_sampled = np.median(times[("reference", name, threads, "sampled")])
                row += (f" {gflop[('reference', name)]:.2f} | {old * 1e3:.1f} | {old_sampled * 1e3:.1f} | "
                        f"{counted / old / matmul_rate:.2f} | {old / seconds:.2f} | {old_sampled / sampled:.2f} |")
            print(row)
        print(f"| 2048^2 matmul | {threads} | {2 * 2048**3 / 1e9:.1f} | "
              f"{np.median(times[('matmul', threads)]) * 1e3:.1f} | | {matmul_rate:.0f} | 1.00 |"
              + (" | | | | | |" if reference else ""))


OP_GROUPS = [  # (group, aten ops), the first group that names an op takes it
    ("convolutions, forward", ("aten::mkldnn_convolution", "aten::convolution", "aten::_convolution")),
    ("convolutions, backward", ("aten::convolution_backward",)),
    ("copies and layout (images, cat, expand)", ("aten::copy_", "aten::cat", "aten::contiguous", "aten::clone",
                                                 "aten::_to_copy", "aten::to")),
    # with the seed axis every linear layer is a batched matmul, as the heads are; without it, addmm and mm
    ("linear layers and heads (matmuls)", ("aten::baddbmm", "aten::bmm", "aten::addmm", "aten::mm")),
    ("ReLU, forward and backward", ("aten::clamp_min", "aten::relu", "aten::relu_", "aten::threshold_backward",
                                    "aten::clamp_min_")),
]


def profile_update(script_name: str = "matd3", reference: Path | None = None, updates: int = 10) -> None:
    """The torch profiler's self time by op of `updates` tank updates, in groups (the optimizers' and the
    soft updates' own ops by their record function), beside the wall time; what is left is Python."""
    from torch.profiler import ProfilerActivity, profile

    envs = make_env("tank_scoring", 8)
    torch.manual_seed(0)
    script = load_script(script_name, reference)
    batch = sample(script, filled_buffer(script, envs, True), 512, np.random.default_rng(1))
    learner = make_learner(script, envs)
    for k in range(2):
        learner.update(batch, k)
    start = time.perf_counter()
    for k in range(updates):
        learner.update(batch, k)
    wall = (time.perf_counter() - start) / updates
    with profile(activities=[ProfilerActivity.CPU]) as profiler:
        for k in range(updates):
            learner.update(batch, k)
    events = profiler.key_averages()
    groups = {name: 0.0 for name, _ in OP_GROUPS}
    optimizer = sum(e.cpu_time_total for e in events if e.key.startswith("Optimizer.")) / updates / 1e3
    optimizer_ops = {"aten::_foreach_add_", "aten::_foreach_mul_", "aten::_foreach_lerp_", "aten::_foreach_addcmul_",
                     "aten::_foreach_addcdiv_", "aten::_foreach_sqrt", "aten::_foreach_div_", "aten::_foreach_add",
                     "aten::_foreach_maximum_"}
    other = 0.0
    for event in events:
        if event.key.startswith("Optimizer.") or event.key in optimizer_ops or not event.key.startswith("aten::"):
            continue
        group = next((name for name, ops in OP_GROUPS if event.key in ops), None)
        if group is None:
            other += event.self_cpu_time_total
        else:
            groups[group] += event.self_cpu_time_total / updates / 1e3
    total_self = sum(e.self_cpu_time_total for e in events) / updates / 1e3
    print(f"\n## Where one {script_name} tank update's time goes ({'reference' if reference else 'this checkout'}, "
          f"{torch.get_num_threads()} threads, load {os.getloadavg()[0]:.2f})\n")
    print(f"wall {wall * 1e3:.1f} ms per update without the profiler; profiled self time {total_self:.1f} ms\n")
    print("| part | ms | share of the profiled time |")
    print("|---|---|---|")
    for name, ms in [*groups.items(), ("optimizers (Adam.step, zero_grad)", optimizer),
                     ("other ops (elementwise, soft updates, clipping, losses)",
                      total_self - sum(groups.values()) - optimizer)]:
        print(f"| {name} | {ms:.1f} | {ms / total_self:.0%} |")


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
        "buffer (add + sample)": cumulative.get(("buffers.py", "add"), 0.0) + cumulative.get(("buffers.py", "sample"), 0.0),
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
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, nargs="+", default=[2], help="torch thread counts to time")
    parser.add_argument("--reference", type=Path, help="another checkout whose scripts are timed alternately")
    parser.add_argument("--scripts", nargs="+", default=SCRIPTS)
    parser.add_argument("--env", default="tank_scoring", help="tank_scoring (batch 512) or simple_spread (batch 1024)")
    parser.add_argument("--ops", action="store_true",
                        help="only the profiler's split of a MATD3 update by op (and the reference's), at --threads")
    parser.add_argument("--profile", action="store_true", help="also profile a 20,000-step MATD3 run")
    args = parser.parse_args()
    keep_freed_memory()  # as a training run does at its start: the updates' memory stays in the process
    if args.ops:
        torch.set_num_threads(args.threads[0])
        for reference in ([args.reference] if args.reference else []) + [None]:
            profile_update("matd3", reference)
        return
    time_updates(args.repeats, args.threads, args.reference, args.scripts, args.env)
    if args.profile:
        profile_run()


if __name__ == "__main__":
    main()
