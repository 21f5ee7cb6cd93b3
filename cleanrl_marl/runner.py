"""Run algorithms x envs x seeds x an argument grid as separate processes, N at a time or on Ray.

    python -m cleanrl_marl.runner --experiment fig6 --algorithms maddpg matd3 m2atd3 mastd3 \\
        --envs simple_spread simple_speaker_listener --seeds 1 2 3 4 5 --jobs 2 -- --total-timesteps 1500000
    python -m cleanrl_marl.runner --experiment fig7 --algorithms m2atd3 --envs simple_spread \\
        --seeds 1 2 3 --grid alpha=0.2,0.5,0.8 -- --total-timesteps 1500000

Each run is the algorithm script itself, started in its own scratch folder
(``<scratch>/<experiment>/<run>/``: its ``runs/`` event files and ``log.txt``, not tracked). A
run is finished once its small CSV summary (cleanrl_marl.summaries) exists in
``<summaries>/<experiment>/<run>.csv``, a folder meant to be committed: rerunning the same
command, on any machine with the same checkout, skips those runs. A run that fails is reported
with the tail of its log and does not stop the others. ``--ray-address`` sends the runs to a Ray
cluster (``pip install -e .[ray]``); without it nothing needs Ray. docs/experiments.md has more.

``--seeds-per-process P`` packs up to P consecutive seeds still to run (of the same algorithm, env
and grid point) into one process of the script, ``--seed S --num-seeds K``, in the folder
``<scratch>/<experiment>/<env>__<algorithm>__<S>-<S+K-1>[...]/``; each seed still gets its own
summary, as a run alone would, so resuming and the figures do not care how the runs were packed.
The default, 1, is a process per seed.

A script's threads are the run's own (``--torch-threads``, given after ``--``, or the env's default) unless
that default would put more threads in a process than its share of the cores: then the runner gives
``--torch-threads`` that share (the cores over ``--jobs``, at least 1; on Ray 1, the core a task asks for).
The tank ids default to 2 threads, and two 2-thread processes on 2 cores wait on each other's threads
(docs/experiments.md).

Since a run starts in its scratch folder, the files that the script's arguments name (``--scenario``,
``--demonstrations``, the folders of ``--opponent pool:DIR``) are made absolute first: a relative path
is read from the folder the runner was started in, and the summary records the absolute one.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import functools
import itertools
import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from cleanrl_marl import summaries
from cleanrl_marl.envs import env_defaults

ALGORITHMS = ("maddpg", "matd3", "m2atd3", "mastd3", "mathd3")
SCRIPTS_DIR = Path(__file__).resolve().parent
DEFAULT_SUMMARIES = Path("benchmark") / "summaries"
DEFAULT_SCRATCH = Path("benchmark") / "results" / "scratch"
LOG_TAIL_LINES = 25


PATH_OPTIONS = ("--scenario", "--demonstrations")  # the scripts' options whose value is a file or folder
POOL_FOLDER = re.compile(r"(?<=pool:)(?!self\b)[^,\s@]+")  # DIR in --opponent's pool:DIR (not pool:self)


def paths_from_here(extra_args: Sequence[str]) -> tuple[str, ...]:
    """``extra_args`` with the files they name made absolute (from the current folder): the scripts run in
    their scratch folders, where a relative path would name nothing."""
    absolute = lambda path: str(Path(path).absolute())
    resolved = list(extra_args)
    for i, arg in enumerate(resolved):
        option, equals, value = arg.partition("=")
        if option == "--opponent" or (i and resolved[i - 1] == "--opponent" and not equals):
            value = value if equals else arg
            value = POOL_FOLDER.sub(lambda match: absolute(match.group()), value)
            resolved[i] = f"{option}={value}" if equals else value
        elif equals and option in PATH_OPTIONS:
            resolved[i] = f"{option}={absolute(value)}"
        elif i and resolved[i - 1] in PATH_OPTIONS and not arg.startswith("-"):
            resolved[i] = absolute(arg)
    return tuple(resolved)


@dataclass(frozen=True)
class Run:
    """One process of an experiment: an algorithm on an env with a seed and one point of the grid."""

    experiment: str
    algorithm: str
    env: str
    seed: int
    grid_point: tuple[tuple[str, str], ...] = ()  # e.g. (("alpha", "0.5"),)
    extra_args: tuple[str, ...] = ()  # the same for every run of the experiment

    @property
    def name(self) -> str:
        """``<env>__<algorithm>__<seed>[__<name>=<value>...]``: the summary's file name without ``.csv``."""
        return self.name_with(self.seed)

    def name_with(self, seeds: int | str) -> str:
        """The run's name with ``seeds`` in the seed's place (``1-3``: the folder of a pack of seeds)."""
        return summaries.run_stem(self.env, self.algorithm, seeds, [f"{k}={v}" for k, v in self.grid_point])

    def arguments(self, num_seeds: int = 1, threads_per_process: int | None = None) -> list[str]:
        """The script's command-line arguments (without the interpreter and the script path); with
        ``num_seeds`` above 1, those of the process that trains this seed and the next ones; with
        ``threads_per_process``, the limit of :meth:`thread_limit`."""
        pack_args = ["--num-seeds", str(num_seeds)] if num_seeds > 1 else []
        grid_args = [arg for name, value in self.grid_point for arg in (f"--{name}", value)]
        thread_args = self.thread_limit(threads_per_process)
        return ["--env", self.env, "--seed", str(self.seed), *pack_args, *grid_args, *self.extra_args, *thread_args]

    def thread_limit(self, threads_per_process: int | None) -> list[str]:
        """``["--torch-threads", N]`` with N = ``threads_per_process`` where the env's default threads are more
        than that and neither the extra arguments nor the grid set them; else nothing (the run's own threads)."""
        given = {name for name, _ in self.grid_point} | {arg[2:].split("=")[0] for arg in self.extra_args
                                                          if arg.startswith("--")}
        default = env_defaults(self.env).get("torch_threads")
        if threads_per_process is None or default is None or default <= threads_per_process or \
                given & {"torch-threads", "torch_threads"}:
            return []
        return ["--torch-threads", str(threads_per_process)]

    def same_but_seed(self) -> tuple:
        """Everything that names the run except its seed: runs that share it can share a process."""
        return self.experiment, self.algorithm, self.env, self.grid_point, self.extra_args

    def metadata(self) -> dict[str, str]:
        """What the summary's header records about the run (read back by cleanrl_marl.summaries)."""
        return {
            "experiment": self.experiment,
            "algorithm": self.algorithm,
            "env": self.env,
            "seed": str(self.seed),
            "grid": " ".join(f"{k}={v}" for k, v in self.grid_point),
            "extra_args": shlex.join(self.extra_args),
        }


@dataclass(frozen=True)
class Pack:
    """The runs of one process: runs that differ only in their seeds, which are consecutive."""

    runs: tuple[Run, ...]

    @property
    def seeds(self) -> list[int]:
        """The runs' seeds, in order."""
        return [run.seed for run in self.runs]

    @property
    def name(self) -> str:
        """The process's scratch folder: the run's name for one seed, ``<env>__<algorithm>__<first>-<last>...``
        for several."""
        first = self.runs[0]
        return first.name if len(self.runs) == 1 else first.name_with(f"{first.seed}-{self.runs[-1].seed}")

    def arguments(self, threads_per_process: int | None = None) -> list[str]:
        """The script's command-line arguments: the first run's, with ``--num-seeds`` for several seeds (and
        ``threads_per_process``: :meth:`Run.thread_limit`)."""
        return self.runs[0].arguments(num_seeds=len(self.runs), threads_per_process=threads_per_process)

    def metadata(self) -> dict[str, str]:
        """What each run's summary records about the process, beside the run's own metadata: for several
        seeds, which ones shared it (and so its ``wall_seconds``); nothing for one seed, as a run alone."""
        return {"seeds_in_process": f"{self.seeds[0]}-{self.seeds[-1]}"} if len(self.runs) > 1 else {}


@dataclass
class Outcome:
    """What came back for one run: its process's exit code and the end of its log, and its summary when it
    succeeded (``error``: why not, when the process exited 0)."""

    run: Run
    pack: Pack
    returncode: int
    wall_seconds: float
    log_tail: str
    summary_csv: str | None = None  # text, so that a run on a Ray worker needs no shared disk
    error: str = ""


@dataclass
class Report:
    """The result of :func:`run_experiment`: the runs skipped as finished, those that finished now, the failures."""

    skipped: list[Run] = field(default_factory=list)
    finished: list[Outcome] = field(default_factory=list)
    failed: list[Outcome] = field(default_factory=list)


def parse_grid(specs: Sequence[str]) -> list[tuple[tuple[str, str], ...]]:
    """Turn ``["alpha=0.2,0.5", "tau=0.01,0.02"]`` into the cartesian product of the grid's points.

    Returns ``[()]`` (one point, no arguments) for an empty grid."""
    axes: list[list[tuple[str, str]]] = []
    names: set[str] = set()
    for spec in specs:
        name, sep, values_text = spec.partition("=")
        name = name.strip().lstrip("-")
        values = [v.strip() for v in values_text.split(",")]
        if not sep or not name or not all(values):
            raise ValueError(f"bad --grid argument {spec!r}: expected NAME=VALUE1,VALUE2,... (e.g. alpha=0.2,0.5,0.8)")
        if name in names:
            raise ValueError(f"bad --grid argument {spec!r}: {name!r} is given twice")
        if len(set(values)) != len(values):
            raise ValueError(f"bad --grid argument {spec!r}: a value is repeated")
        names.add(name)
        axes.append([(name, value) for value in values])
    return list(itertools.product(*axes))


def build_runs(
    experiment: str,
    algorithms: Sequence[str],
    envs: Sequence[str],
    seeds: Sequence[int],
    grid: Sequence[str] = (),
    extra_args: Sequence[str] = (),
) -> list[Run]:
    """Every run of algorithms x envs x seeds x grid points, in that nesting order."""
    unknown = [a for a in algorithms if a not in ALGORITHMS]
    if unknown:
        raise ValueError(f"unknown algorithm(s) {unknown}: choose from {list(ALGORITHMS)}")
    if not experiment or "/" in experiment or experiment.startswith("."):
        raise ValueError(f"bad experiment name {experiment!r}: it names a folder, so no '/' and no leading '.'")
    for what, values in (("algorithm", algorithms), ("env", envs), ("seed", seeds)):
        if not values:
            raise ValueError(f"no {what} given")
        if len(set(values)) != len(values):
            raise ValueError(f"a {what} is repeated in {list(values)}")
    points = parse_grid(grid)
    grid_names = {name for point in points for name, _ in point}
    flags = [arg for arg in extra_args if arg.startswith("--")]
    clashing = [flag for flag in flags if flag[2:].split("=")[0] in grid_names | {"env", "seed"}]
    if clashing:
        raise ValueError(f"extra argument(s) {clashing} clash with the grid, --envs or --seeds; give each once")
    packing = [name for name in [*grid_names, *(flag[2:].split("=")[0] for flag in flags)]
               if name.replace("_", "-") == "num-seeds"]
    if packing:
        raise ValueError(f"--{packing[0]} is the runner's to set: give the seeds with --seeds and how many "
                         "share a process with --seeds-per-process")
    return [
        Run(experiment, algorithm, env, seed, point, paths_from_here(extra_args))
        for algorithm, env, seed, point in itertools.product(algorithms, envs, seeds, points)
    ]


def pack_seeds(seeds: Sequence[int], per_process: int) -> list[list[int]]:
    """``seeds`` in order, cut into runs of consecutive seeds (``s, s + 1, ...``) of at most ``per_process``.

    ``[1, 2, 3, 5, 6]`` with 2 per process gives ``[[1, 2], [3], [5, 6]]``."""
    check_positive("--seeds-per-process", per_process)
    packs: list[list[int]] = []
    for seed in sorted(seeds):
        if packs and seed == packs[-1][-1] + 1 and len(packs[-1]) < per_process:
            packs[-1].append(seed)
        else:
            packs.append([seed])
    return packs


def pack_runs(runs: Sequence[Run], per_process: int) -> list[Pack]:
    """The processes that run ``runs``: those that differ only in their seeds, packed by :func:`pack_seeds`,
    in the order of the runs (a pack where its first seed's run is)."""
    by_rest: dict[tuple, dict[int, Run]] = {}
    for run in runs:
        by_rest.setdefault(run.same_but_seed(), {})[run.seed] = run
    packs = [Pack(tuple(group[seed] for seed in seeds))
             for group in by_rest.values() for seeds in pack_seeds(list(group), per_process)]
    position = {run: index for index, run in enumerate(runs)}
    return sorted(packs, key=lambda pack: position[pack.runs[0]])


def check_positive(flag: str, value: int) -> None:
    """Refuse a count below 1, naming its flag."""
    if value < 1:
        raise ValueError(f"{flag} must be at least 1, got {value}")


def plan(runs: Sequence[Run], summaries_dir: str | Path, seeds_per_process: int = 1) -> tuple[list[Run], list[Pack]]:
    """The runs finished before (their summaries exist) and the processes that run the others."""
    check_positive("--seeds-per-process", seeds_per_process)
    finished = [run for run in runs if is_finished(run, Path(summaries_dir))]
    return finished, pack_runs([run for run in runs if run not in finished], seeds_per_process)


def summary_path(run: Run, summaries_dir: Path) -> Path:
    """Where the run's CSV summary lives; the run counts as finished once this file exists."""
    return Path(summaries_dir) / run.experiment / f"{run.name}.csv"


def is_finished(run: Run, summaries_dir: Path) -> bool:
    """Whether the run's summary exists; raises if it was made with other extra arguments."""
    path = summary_path(run, summaries_dir)
    if not path.exists():
        return False
    recorded = summaries.read_summary(path).metadata.get("extra_args", "")
    if recorded != shlex.join(run.extra_args):
        raise ValueError(
            f"{path} was made with the extra arguments {recorded!r}, not {shlex.join(run.extra_args)!r}: "
            "use another --experiment name, or delete the summaries of the old one"
        )
    return True


def available_cores() -> int:
    """The CPU cores this process may run on (its affinity where the OS tells it, else every core)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def threads_per_process(jobs: int, ray_address: str | None = None) -> int:
    """A process's share of the cores: locally the cores over ``jobs`` (at least 1), on Ray 1 (a task's one CPU)."""
    return 1 if ray_address is not None else max(1, available_cores() // jobs)


def execute(pack: Pack, scratch_dir: str | Path, bin_steps: int = summaries.DEFAULT_BIN_STEPS,
            threads_per_process: int | None = None) -> list[Outcome]:
    """Run one process of the script to its end in a fresh scratch folder and summarize each seed's event files;
    ``threads_per_process``: the process's share of the cores (:meth:`Run.thread_limit`).

    Resolves the script and the interpreter where it runs, so that it works the same on a Ray worker."""
    first = pack.runs[0]
    workdir = Path(scratch_dir) / first.experiment / pack.name
    shutil.rmtree(workdir, ignore_errors=True)  # what an interrupted attempt left is not worth resuming
    workdir.mkdir(parents=True)
    log_path = workdir / "log.txt"
    command = [sys.executable, str(SCRIPTS_DIR / f"{first.algorithm}.py"), *pack.arguments(threads_per_process)]
    start = time.perf_counter()
    with open(log_path, "w") as log:
        log.write(shlex.join(command) + "\n")
        log.flush()
        returncode = subprocess.run(command, cwd=workdir, stdout=log, stderr=subprocess.STDOUT).returncode
    wall_seconds = time.perf_counter() - start
    outcomes = [Outcome(run, pack, returncode, wall_seconds, tail(log_path)) for run in pack.runs]
    if returncode != 0:
        return outcomes
    process_metadata = {**pack.metadata(), "wall_seconds": f"{wall_seconds:.1f}"}
    for outcome in outcomes:
        try:
            outcome.summary_csv = summarize(outcome.run, workdir, process_metadata, bin_steps)
        except Exception as error:  # noqa: BLE001 - a run without usable event files is a failed run
            outcome.returncode = 1
            outcome.error = f"could not summarize the run: {error!r}"
    return outcomes


def summarize(run: Run, workdir: Path, process_metadata: Mapping[str, str], bin_steps: int) -> str:
    """The CSV summary of the run's event folder under ``workdir/runs``: the run's metadata, then its
    process's (``wall_seconds``, the seeds that shared it)."""
    return summaries.summarize_events(event_folder(run, workdir), {**run.metadata(), **process_metadata}, bin_steps)


def event_folder(run: Run, workdir: Path) -> Path:
    """The one folder of the run's seed under ``workdir/runs``, which the scripts name
    ``<env>__<exp_name>__<seed>__<time>``."""
    runs_dir = workdir / "runs"
    folders = [d for d in (runs_dir.iterdir() if runs_dir.is_dir() else [])
               if d.is_dir() and d.name.rsplit("__", 2)[-2:-1] == [str(run.seed)]]
    if len(folders) != 1:
        raise RuntimeError(f"expected one run folder of seed {run.seed} in {runs_dir}, found {len(folders)}")
    return folders[0]


def tail(path: Path, lines: int = LOG_TAIL_LINES) -> str:
    """The last lines of a text file."""
    return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])


def write_summary(outcome: Outcome, summaries_dir: Path) -> Path:
    """Write a finished run's summary; written whole and then renamed, so a summary is never half there."""
    path = summary_path(outcome.run, summaries_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(".csv.partial")
    partial.write_text(outcome.summary_csv)
    partial.replace(path)
    return path


Submit = Callable[[Pack], concurrent.futures.Future]


def run_experiment(
    runs: Sequence[Run],
    summaries_dir: str | Path = DEFAULT_SUMMARIES,
    scratch_dir: str | Path = DEFAULT_SCRATCH,
    jobs: int = 2,
    ray_address: str | None = None,
    bin_steps: int = summaries.DEFAULT_BIN_STEPS,
    progress: bool = True,
    seeds_per_process: int = 1,
) -> Report:
    """Run every run whose summary is missing, ``jobs`` processes at a time, each process up to
    ``seeds_per_process`` consecutive seeds (:func:`pack_runs`); report the skipped, finished and failed runs.

    Locally, each process is a subprocess of a thread of this process. With ``ray_address`` (a cluster's
    address, ``auto``, or ``local`` for a Ray instance on this machine), each process is a Ray task.
    The summaries of a process's seeds are written here as soon as it succeeds."""
    check_positive("--jobs", jobs)
    summaries_dir, scratch_dir = Path(summaries_dir), Path(scratch_dir).resolve()
    finished, packs = plan(runs, summaries_dir, seeds_per_process)
    report = Report(skipped=finished)
    if ray_address is None:
        with concurrent.futures.ThreadPoolExecutor(jobs) as pool:
            submit = functools.partial(pool.submit, execute, scratch_dir=scratch_dir, bin_steps=bin_steps,
                                       threads_per_process=threads_per_process(jobs))
            _schedule(packs, submit, jobs, summaries_dir, report, progress)
    else:
        _schedule(packs, ray_submitter(ray_address, scratch_dir, bin_steps), jobs, summaries_dir, report, progress)
    return report


def _schedule(packs: Sequence[Pack], submit: Submit, jobs: int, summaries_dir: Path, report: Report,
              progress: bool) -> None:
    # at most `jobs` processes in flight, so that "running" in the progress bar is what really runs
    queue = list(packs)
    in_flight: dict[concurrent.futures.Future, Pack] = {}
    with tqdm(total=sum(len(pack.runs) for pack in packs), unit="run", disable=not progress,
              dynamic_ncols=True) as bar:
        bar.set_postfix(running=0, failed=0)
        while queue or in_flight:
            while queue and len(in_flight) < jobs:
                pack = queue.pop(0)
                in_flight[submit(pack)] = pack
            bar.set_postfix(running=sum(len(pack.runs) for pack in in_flight.values()), failed=len(report.failed))
            done, _ = concurrent.futures.wait(in_flight, return_when=concurrent.futures.FIRST_COMPLETED)
            for future in done:
                del in_flight[future]
                outcomes = future.result()
                for outcome in outcomes:
                    if outcome.returncode == 0:
                        write_summary(outcome, summaries_dir)
                        report.finished.append(outcome)
                    else:
                        report.failed.append(outcome)
                failed = [outcome for outcome in outcomes if outcome.returncode != 0]
                if failed:
                    bar.write(failure_message(failed))
                bar.update(len(outcomes))
            bar.set_postfix(running=sum(len(pack.runs) for pack in in_flight.values()), failed=len(report.failed))


def ray_submitter(address: str, scratch_dir: Path, bin_steps: int) -> Submit:
    """Connect to Ray (unless this process already is) and return a function that starts one process as a task."""
    try:
        import ray
    except ImportError as error:
        raise RuntimeError("--ray-address needs Ray: pip install -e '.[ray]'") from error
    if not ray.is_initialized():
        ray.init(address=None if address == "local" else address)
    remote_execute = ray.remote(num_cpus=1)(execute)  # one core per process, and one thread for it
    threads = threads_per_process(1, address)
    return lambda pack: remote_execute.remote(pack, str(scratch_dir), bin_steps, threads).future()


def failure_message(failed: Sequence[Outcome]) -> str:
    """The report of the failed runs of one process: the runs (the process and its failed seeds, when it
    had several), its exit code and wall time, the tail of its log, and why a run that exited 0 failed."""
    pack = failed[0].pack
    several = len(pack.runs) > 1
    who = f"{pack.name} seed(s) {' '.join(str(o.run.seed) for o in failed)}" if several else pack.name
    notes = [f"[runner] seed {o.run.seed}: {o.error}" if several else f"[runner] {o.error}" for o in failed if o.error]
    lines = failed[0].log_tail.splitlines() + notes
    indented = "\n".join("    " + line for line in lines)
    return f"FAILED {who} (exit code {failed[0].returncode}, {failed[0].wall_seconds:.0f} s):\n{indented}"


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line: the runner's options, then ``--`` and the arguments passed to every script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    extra: list[str] = []
    if "--" in argv:
        split = argv.index("--")
        argv, extra = argv[:split], argv[split + 1:]
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        usage="python -m cleanrl_marl.runner --experiment NAME --algorithms ... --envs ... --seeds ... "
              "[options] [-- SCRIPT ARGS]",
    )
    parser.add_argument("--experiment", required=True, help="the name of the experiment (a folder of summaries)")
    parser.add_argument("--algorithms", nargs="+", required=True, choices=ALGORITHMS, metavar="ALGORITHM",
                        help=f"any of {', '.join(ALGORITHMS)}")
    parser.add_argument("--envs", nargs="+", required=True, help="env ids (docs/envs.md)")
    parser.add_argument("--seeds", nargs="+", type=int, required=True)
    parser.add_argument("--grid", nargs="+", default=[], metavar="NAME=V1,V2",
                        help="script arguments to sweep, e.g. alpha=0.2,0.5,0.8 (several: their product)")
    parser.add_argument("--jobs", type=int, default=2, help="processes at the same time (default 2)")
    parser.add_argument("--seeds-per-process", type=int, default=1, metavar="P",
                        help="up to P consecutive seeds trained by one process (the script's --num-seeds); "
                             "default 1: a process per seed")
    parser.add_argument("--ray-address", default=None,
                        help="run on Ray: a cluster's address, 'auto', or 'local' for a new instance here")
    parser.add_argument("--summaries", type=Path, default=DEFAULT_SUMMARIES,
                        help=f"folder of the committed CSV summaries (default {DEFAULT_SUMMARIES})")
    parser.add_argument("--scratch", type=Path, default=DEFAULT_SCRATCH,
                        help=f"folder of the runs' event files and logs, not committed (default {DEFAULT_SCRATCH})")
    parser.add_argument("--bin-steps", type=int, default=summaries.DEFAULT_BIN_STEPS,
                        help="env steps per point of the summarized curves")
    parser.add_argument("--dry-run", action="store_true", help="list the finished runs and the processes still to run")
    args = parser.parse_args(argv)
    args.extra = extra
    return args


def print_plan(runs: Sequence[Run], finished: Sequence[Run], packs: Sequence[Pack], threads: int | None = None) -> None:
    """``--dry-run``: in the runs' order, each finished run, and each process to run with its arguments
    (``threads``: the process's share of the cores, :meth:`Run.thread_limit`)."""
    first_runs = {pack.runs[0]: pack for pack in packs}
    for run in runs:
        if run in finished:
            print(f"{'finished':9s} {run.name}: {shlex.join(run.arguments())}")
        elif run in first_runs:
            print(f"{'to run':9s} {first_runs[run].name}: {shlex.join(first_runs[run].arguments(threads))}")


def main(argv: Sequence[str] | None = None) -> int:
    """The command-line entry point; returns 1 when a run failed."""
    args = parse_args(argv)
    try:
        runs = build_runs(args.experiment, args.algorithms, args.envs, args.seeds, args.grid, args.extra)
        if args.dry_run:
            print_plan(runs, *plan(runs, args.summaries, args.seeds_per_process),
                       threads_per_process(args.jobs, args.ray_address))
            return 0
        report = run_experiment(runs, args.summaries, args.scratch, args.jobs, args.ray_address, args.bin_steps,
                                seeds_per_process=args.seeds_per_process)
    except ValueError as error:
        sys.exit(f"error: {error}")
    print(f"{len(report.finished)} finished, {len(report.skipped)} skipped (finished before), "
          f"{len(report.failed)} failed; summaries in {args.summaries / args.experiment}")
    for outcome in report.failed:
        print(f"  failed: {outcome.run.name} (log: {args.scratch / args.experiment / outcome.pack.name / 'log.txt'})")
    return 1 if report.failed else 0


if __name__ == "__main__":
    sys.exit(main())
