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
"""

from __future__ import annotations

import argparse
import concurrent.futures
import functools
import itertools
import shlex
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from cleanrl_marl import summaries

ALGORITHMS = ("maddpg", "matd3", "m2atd3", "mastd3", "mathd3")
SCRIPTS_DIR = Path(__file__).resolve().parent
DEFAULT_SUMMARIES = Path("benchmark") / "summaries"
DEFAULT_SCRATCH = Path("benchmark") / "results" / "scratch"
LOG_TAIL_LINES = 25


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
        return summaries.run_stem(self.env, self.algorithm, self.seed, [f"{k}={v}" for k, v in self.grid_point])

    def arguments(self) -> list[str]:
        """The script's command-line arguments (without the interpreter and the script path)."""
        grid_args = [arg for name, value in self.grid_point for arg in (f"--{name}", value)]
        return ["--env", self.env, "--seed", str(self.seed), *grid_args, *self.extra_args]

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


@dataclass
class Outcome:
    """What came back from one run: its exit code, the end of its log, and its summary when it succeeded."""

    run: Run
    returncode: int
    wall_seconds: float
    log_tail: str
    summary_csv: str | None = None  # text, so that a run on a Ray worker needs no shared disk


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
    return [
        Run(experiment, algorithm, env, seed, point, tuple(extra_args))
        for algorithm, env, seed, point in itertools.product(algorithms, envs, seeds, points)
    ]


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


def execute(run: Run, scratch_dir: str | Path, bin_steps: int = summaries.DEFAULT_BIN_STEPS) -> Outcome:
    """Run one script to its end in a fresh scratch folder and summarize its event files.

    Resolves the script and the interpreter where it runs, so that it works the same on a Ray worker."""
    workdir = Path(scratch_dir) / run.experiment / run.name
    shutil.rmtree(workdir, ignore_errors=True)  # what an interrupted attempt left is not worth resuming
    workdir.mkdir(parents=True)
    log_path = workdir / "log.txt"
    command = [sys.executable, str(SCRIPTS_DIR / f"{run.algorithm}.py"), *run.arguments()]
    start = time.perf_counter()
    with open(log_path, "w") as log:
        log.write(shlex.join(command) + "\n")
        log.flush()
        returncode = subprocess.run(command, cwd=workdir, stdout=log, stderr=subprocess.STDOUT).returncode
    wall_seconds = time.perf_counter() - start
    outcome = Outcome(run, returncode, wall_seconds, tail(log_path))
    if returncode == 0:
        try:
            outcome.summary_csv = summarize(run, workdir, wall_seconds, bin_steps)
        except Exception as error:  # noqa: BLE001 - a run without usable event files is a failed run
            outcome.returncode = 1
            outcome.log_tail += f"\n[runner] could not summarize the run: {error!r}"
    return outcome


def summarize(run: Run, workdir: Path, wall_seconds: float, bin_steps: int) -> str:
    """The CSV summary of the one event folder the script wrote under ``workdir/runs``."""
    event_dirs = [d for d in (workdir / "runs").iterdir() if d.is_dir()] if (workdir / "runs").is_dir() else []
    if len(event_dirs) != 1:
        raise RuntimeError(f"expected one run folder in {workdir / 'runs'}, found {len(event_dirs)}")
    metadata = {**run.metadata(), "wall_seconds": f"{wall_seconds:.1f}"}
    return summaries.summarize_events(event_dirs[0], metadata, bin_steps)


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


Submit = Callable[[Run], concurrent.futures.Future]


def run_experiment(
    runs: Sequence[Run],
    summaries_dir: str | Path = DEFAULT_SUMMARIES,
    scratch_dir: str | Path = DEFAULT_SCRATCH,
    jobs: int = 2,
    ray_address: str | None = None,
    bin_steps: int = summaries.DEFAULT_BIN_STEPS,
    progress: bool = True,
) -> Report:
    """Run every run whose summary is missing, ``jobs`` at a time; report the skipped, finished and failed runs.

    Locally, each run is a subprocess of a thread of this process. With ``ray_address`` (a cluster's
    address, ``auto``, or ``local`` for a Ray instance on this machine), each run is a Ray task.
    A summary is written here as soon as its run succeeds."""
    if jobs < 1:
        raise ValueError(f"--jobs must be at least 1, got {jobs}")
    summaries_dir, scratch_dir = Path(summaries_dir), Path(scratch_dir).resolve()
    report = Report()
    pending = []
    for run in runs:
        (report.skipped if is_finished(run, summaries_dir) else pending).append(run)
    if ray_address is None:
        with concurrent.futures.ThreadPoolExecutor(jobs) as pool:
            submit = functools.partial(pool.submit, execute, scratch_dir=scratch_dir, bin_steps=bin_steps)
            _schedule(pending, submit, jobs, summaries_dir, report, progress)
    else:
        _schedule(pending, ray_submitter(ray_address, scratch_dir, bin_steps), jobs, summaries_dir, report, progress)
    return report


def _schedule(pending: Sequence[Run], submit: Submit, jobs: int, summaries_dir: Path, report: Report,
              progress: bool) -> None:
    # at most `jobs` runs in flight, so that "running" in the progress bar is what really runs
    queue = list(pending)
    in_flight: set[concurrent.futures.Future] = set()
    with tqdm(total=len(pending), unit="run", disable=not progress, dynamic_ncols=True) as bar:
        bar.set_postfix(running=0, failed=0)
        while queue or in_flight:
            while queue and len(in_flight) < jobs:
                in_flight.add(submit(queue.pop(0)))
            bar.set_postfix(running=len(in_flight), failed=len(report.failed))
            done, in_flight = concurrent.futures.wait(in_flight, return_when=concurrent.futures.FIRST_COMPLETED)
            for future in done:
                outcome = future.result()
                if outcome.returncode == 0:
                    write_summary(outcome, summaries_dir)
                    report.finished.append(outcome)
                else:
                    report.failed.append(outcome)
                    bar.write(failure_message(outcome))
                bar.update(1)
            bar.set_postfix(running=len(in_flight), failed=len(report.failed))


def ray_submitter(address: str, scratch_dir: Path, bin_steps: int) -> Submit:
    """Connect to Ray (unless this process already is) and return a function that starts one run as a task."""
    try:
        import ray
    except ImportError as error:
        raise RuntimeError("--ray-address needs Ray: pip install -e '.[ray]'") from error
    if not ray.is_initialized():
        ray.init(address=None if address == "local" else address)
    remote_execute = ray.remote(num_cpus=1)(execute)  # one core per run, like the local path
    return lambda run: remote_execute.remote(run, str(scratch_dir), bin_steps).future()


def failure_message(outcome: Outcome) -> str:
    """A failed run's report: its name, exit code, command line and the tail of its log."""
    indented = "\n".join("    " + line for line in outcome.log_tail.splitlines())
    return f"FAILED {outcome.run.name} (exit code {outcome.returncode}, {outcome.wall_seconds:.0f} s):\n{indented}"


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
    parser.add_argument("--jobs", type=int, default=2, help="runs at the same time (default 2)")
    parser.add_argument("--ray-address", default=None,
                        help="run on Ray: a cluster's address, 'auto', or 'local' for a new instance here")
    parser.add_argument("--summaries", type=Path, default=DEFAULT_SUMMARIES,
                        help=f"folder of the committed CSV summaries (default {DEFAULT_SUMMARIES})")
    parser.add_argument("--scratch", type=Path, default=DEFAULT_SCRATCH,
                        help=f"folder of the runs' event files and logs, not committed (default {DEFAULT_SCRATCH})")
    parser.add_argument("--bin-steps", type=int, default=summaries.DEFAULT_BIN_STEPS,
                        help="env steps per point of the summarized curves")
    parser.add_argument("--dry-run", action="store_true", help="list the runs and whether each is finished")
    args = parser.parse_args(argv)
    args.extra = extra
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """The command-line entry point; returns 1 when a run failed."""
    args = parse_args(argv)
    try:
        runs = build_runs(args.experiment, args.algorithms, args.envs, args.seeds, args.grid, args.extra)
        if args.dry_run:
            for run in runs:
                state = "finished" if is_finished(run, args.summaries) else "to run"
                print(f"{state:9s} {run.name}: {shlex.join(run.arguments())}")
            return 0
        report = run_experiment(runs, args.summaries, args.scratch, args.jobs, args.ray_address, args.bin_steps)
    except ValueError as error:
        sys.exit(f"error: {error}")
    print(f"{len(report.finished)} finished, {len(report.skipped)} skipped (finished before), "
          f"{len(report.failed)} failed; summaries in {args.summaries / args.experiment}")
    for outcome in report.failed:
        print(f"  failed: {outcome.run.name} (log: {args.scratch / args.experiment / outcome.run.name / 'log.txt'})")
    return 1 if report.failed else 0


if __name__ == "__main__":
    sys.exit(main())
