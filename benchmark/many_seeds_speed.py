"""Runs per hour of many seeds in one process (the scripts' --num-seeds) against one process per seed.

    python benchmark/many_seeds_speed.py --algorithm matd3 --env simple_spread --seeds 20 -- --torch-threads 2
    python benchmark/many_seeds_speed.py --algorithm matd3 --env tank_scoring --seeds 5 --separate-jobs 2

One invocation times, one after the other on the same machine (nothing else should run meanwhile):

- ``one``: seed 1 alone, one process (the script's defaults and the arguments after ``--``);
- ``batched``: seeds 1..K in one process (``--num-seeds K``);
- ``separate`` (with ``--separate-jobs J``): seeds 1..K as K processes, J at a time, as the runner runs them.

It prints each mode's wall time, runs per hour and the peak resident memory of its largest process, and
the ratios. With ``--experiment NAME`` the batched seeds' summaries go to ``benchmark/summaries/NAME``
(the runner's format), so their learning can be compared with separate runs of the same seeds
(``python -m cleanrl_marl.plots``). The processes run through the runner's own ``execute``, so each is
exactly the process the runner would start.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import resource
import time
from pathlib import Path

from cleanrl_marl import runner

RESULTS = Path("benchmark/results/many_seeds")


def peak_child_memory_gib() -> float:
    """The largest resident set of any child process that has ended so far (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 2**20


def timed(packs: list[runner.Pack], jobs: int, scratch: Path) -> tuple[float, list[runner.Outcome]]:
    """Run the packs, ``jobs`` processes at a time; (wall seconds of all of them, their outcomes)."""
    start = time.perf_counter()
    with concurrent.futures.ThreadPoolExecutor(jobs) as pool:
        outcomes = [o for outcome_list in pool.map(lambda pack: runner.execute(pack, scratch), packs) for o in outcome_list]
    failed = [o for o in outcomes if o.returncode != 0]
    if failed:
        raise SystemExit(runner.failure_message(failed))
    return time.perf_counter() - start, outcomes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algorithm", default="matd3", choices=runner.ALGORITHMS)
    parser.add_argument("--env", default="simple_spread")
    parser.add_argument("--seeds", type=int, default=20, help="K: seeds 1..K in the batched process")
    parser.add_argument("--separate-jobs", type=int, default=0, help="also time the K seeds as separate "
                        "processes, this many at a time (0: not)")
    parser.add_argument("--modes", nargs="*", default=["one", "batched"], choices=["one", "batched"],
                        help="which of one / batched to time (separate: --separate-jobs); each mode's own "
                        "script arguments can differ between invocations (say --torch-threads 2 for batched)")
    parser.add_argument("--experiment", help="write the batched seeds' summaries to benchmark/summaries/NAME")
    parser.add_argument("script_args", nargs="*", help="after --: the script's arguments, the same for every mode")
    args = parser.parse_args()

    experiment = args.experiment or "many_seeds_speed"
    runs = runner.build_runs(experiment, [args.algorithm], [args.env], list(range(1, args.seeds + 1)),
                             extra_args=args.script_args)
    scratch = RESULTS / "scratch"
    results: dict[str, dict[str, float]] = {}

    def record(mode: str, seconds: float, processes: int) -> None:
        runs_done = 1 if mode == "one" else args.seeds
        results[mode] = {"wall_seconds": round(seconds, 1), "runs": runs_done, "processes": processes,
                         "runs_per_hour": round(runs_done * 3600 / seconds, 2),
                         "peak_memory_gib_so_far": round(peak_child_memory_gib(), 2)}
        print(f"{mode:>9}: {runs_done} run(s) in {seconds:8.1f} s ({processes} process(es)), "
              f"{results[mode]['runs_per_hour']:.2f} runs/hour, peak RSS so far {results[mode]['peak_memory_gib_so_far']:.2f} GiB",
              flush=True)

    # smallest first: the peak memory reported after each mode is then that mode's largest process
    if "one" in args.modes:
        seconds, _ = timed([runner.Pack((runs[0],))], 1, scratch)
        record("one", seconds, 1)
    if args.separate_jobs:
        seconds, _ = timed([runner.Pack((run,)) for run in runs], args.separate_jobs, scratch)
        record("separate", seconds, args.seeds)
    if "batched" in args.modes:
        seconds, outcomes = timed([runner.Pack(tuple(runs))], 1, scratch)
        record("batched", seconds, 1)
        if args.experiment:
            for outcome in outcomes:
                runner.write_summary(outcome, Path(runner.DEFAULT_SUMMARIES))

    if "one" in results and "batched" in results:
        ratio = results["batched"]["wall_seconds"] / results["one"]["wall_seconds"]
        print(f"batched / one wall time: {ratio:.2f}x for {args.seeds} seeds "
              f"({results['batched']['runs_per_hour'] / results['one']['runs_per_hour']:.2f}x the runs per hour)")
    if "separate" in results and "batched" in results:
        print(f"batched vs separate: {results['batched']['runs_per_hour'] / results['separate']['runs_per_hour']:.2f}x "
              "the runs per hour")
    RESULTS.mkdir(parents=True, exist_ok=True)
    modes = "_".join(results)
    out = RESULTS / f"{args.env}__{args.algorithm}__{args.seeds}__{modes}.json"
    out.write_text(json.dumps({"args": vars(args), "results": results}, indent=2))
    print(f"written to {out}")


if __name__ == "__main__":
    main()
