"""The runner: the argument grid, crash reporting, skipping finished runs, packing seeds into processes, the CLI,
and the Ray path, on tiny runs."""

import numpy as np
import pytest

from cleanrl_marl import plots, runner
from cleanrl_marl.summaries import load_summaries, read_summary

# a few seconds per run: 400 env steps on 2 copies, learning from step 100
TINY = ["--total-timesteps", "400", "--learning-starts", "100", "--batch-size", "32", "--num-envs", "2",
        "--eval-interval", "0"]


def test_grid_is_the_product_of_its_axes():
    assert runner.parse_grid([]) == [()]
    assert runner.parse_grid(["alpha=0.2,0.5", "--tau=0.01,0.02"]) == [
        (("alpha", "0.2"), ("tau", "0.01")), (("alpha", "0.2"), ("tau", "0.02")),
        (("alpha", "0.5"), ("tau", "0.01")), (("alpha", "0.5"), ("tau", "0.02"))]


@pytest.mark.parametrize("spec, problem", [
    ("alpha", "expected NAME=VALUE1,VALUE2"),
    ("=0.2", "expected NAME=VALUE1,VALUE2"),
    ("alpha=0.2,,0.5", "expected NAME=VALUE1,VALUE2"),
    ("alpha=0.2,0.2", "a value is repeated"),
])
def test_bad_grid_arguments_are_named(spec, problem):
    with pytest.raises(ValueError, match=f"bad --grid argument '{spec}': {problem}"):
        runner.parse_grid([spec])
    with pytest.raises(ValueError, match="'alpha' is given twice"):
        runner.parse_grid(["alpha=1", "alpha=2"])


def test_build_runs_names_and_arguments():
    runs = runner.build_runs("fig7", ["m2atd3", "matd3"], ["simple_spread"], [1, 2], ["alpha=0.2,0.8"],
                             ["--total-timesteps", "1000"])
    assert [r.name for r in runs] == [
        "simple_spread__m2atd3__1__alpha=0.2", "simple_spread__m2atd3__1__alpha=0.8",
        "simple_spread__m2atd3__2__alpha=0.2", "simple_spread__m2atd3__2__alpha=0.8",
        "simple_spread__matd3__1__alpha=0.2", "simple_spread__matd3__1__alpha=0.8",
        "simple_spread__matd3__2__alpha=0.2", "simple_spread__matd3__2__alpha=0.8"]
    assert runs[1].arguments() == ["--env", "simple_spread", "--seed", "1", "--alpha", "0.8",
                                   "--total-timesteps", "1000"]
    assert runner.build_runs("x", ["maddpg"], ["simple_spread"], [3])[0].name == "simple_spread__maddpg__3"



def test_a_process_gets_no_more_torch_threads_than_its_share_of_the_cores(monkeypatch):
    """The tank ids default to 2 threads: with 2 jobs on 2 cores the runner gives 1; where the run sets its threads,
    where its share is 2, and on MPE (the scripts' own 1 thread) it adds nothing."""
    tank, = runner.build_runs("x", ["matd3"], ["tank_battle"], [1], extra_args=["--total-timesteps", "1000"])
    assert tank.arguments(threads_per_process=1)[-2:] == ["--torch-threads", "1"]
    assert runner.Pack((tank,)).arguments(1) == tank.arguments(threads_per_process=1)
    assert "--torch-threads" not in tank.arguments(threads_per_process=2)
    assert "--torch-threads" not in tank.arguments()
    given = runner.build_runs("x", ["matd3"], ["tank_battle"], [1], extra_args=["--torch-threads=2"])[0]
    assert given.arguments(threads_per_process=1).count("--torch-threads=2") == 1
    assert "--torch-threads" not in given.arguments(threads_per_process=1)
    swept = runner.build_runs("x", ["matd3"], ["tank_battle"], [1], grid=["torch-threads=1,2"])[1]
    assert swept.arguments(threads_per_process=1)[-2:] == ["--torch-threads", "2"]
    mpe, = runner.build_runs("x", ["matd3"], ["simple_spread"], [1])
    assert "--torch-threads" not in mpe.arguments(threads_per_process=1)
    monkeypatch.setattr(runner, "available_cores", lambda: 2)
    assert [runner.threads_per_process(jobs) for jobs in (1, 2, 3)] == [2, 1, 1]
    assert runner.threads_per_process(1, ray_address="local") == 1

def test_the_files_the_scripts_arguments_name_are_made_absolute_since_a_run_starts_in_its_scratch_folder(
        tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    extra = ["--scenario", "maps/a.xlsx", "--demonstrations=games", "--opponent", "bot:easy,pool:old@100 pool:self@200",
             "--total-timesteps", "1000", "--exp-name", "games"]
    run = runner.build_runs("x", ["matd3"], ["tank_battle"], [1], extra_args=extra)[0]
    assert run.arguments()[4:] == [
        "--scenario", str(tmp_path / "maps/a.xlsx"), f"--demonstrations={tmp_path / 'games'}", "--opponent",
        f"bot:easy,pool:{tmp_path / 'old'}@100 pool:self@200", "--total-timesteps", "1000", "--exp-name", "games"]
    assert runner.paths_from_here(["--scenario", "/maps/a.xlsx", "--opponent=pool:/p"]) == \
        ("--scenario", "/maps/a.xlsx", "--opponent=pool:/p")


@pytest.mark.parametrize("kwargs, problem", [
    ({"algorithms": ["ddpg"]}, r"unknown algorithm\(s\) \['ddpg'\]"),
    ({"seeds": [1, 1]}, "a seed is repeated"),
    ({"envs": []}, "no env given"),
    ({"experiment": "a/b"}, "bad experiment name 'a/b'"),
    ({"grid": ["alpha=0.5"], "extra_args": ["--alpha", "0.2"]}, r"\['--alpha'\] clash"),
    ({"extra_args": ["--seed=4"]}, r"\['--seed=4'\] clash"),
    ({"extra_args": ["--num-seeds", "3"]}, "--num-seeds is the runner's to set: .* --seeds-per-process"),
    ({"grid": ["num_seeds=1,2"]}, "--num_seeds is the runner's to set"),
])
def test_bad_run_sets_are_named(kwargs, problem):
    arguments = {"experiment": "x", "algorithms": ["matd3"], "envs": ["simple_spread"], "seeds": [1], **kwargs}
    with pytest.raises(ValueError, match=problem):
        runner.build_runs(**arguments)


def test_a_crash_is_reported_the_others_finish_and_a_rerun_skips_what_finished(tmp_path):
    summaries, scratch = tmp_path / "summaries", tmp_path / "scratch"
    runs = runner.build_runs("t", ["matd3"], ["no_such_env", "simple_spread"], [1], extra_args=TINY)
    report = runner.run_experiment(runs, summaries, scratch, jobs=2, progress=False)

    [failed] = report.failed
    assert failed.run.env == "no_such_env" and failed.returncode != 0
    assert "error: --env: unknown env id 'no_such_env'" in failed.log_tail  # the script's own one-line error
    assert runner.failure_message([failed]).startswith("FAILED no_such_env__matd3__1 (exit code")
    assert not runner.summary_path(failed.run, summaries).exists()

    [finished] = report.finished
    path = runner.summary_path(finished.run, summaries)
    assert path == summaries / "t" / "simple_spread__matd3__1.csv"
    summary = read_summary(path)
    assert summary.field("algorithm") == "matd3" and summary.field("num_envs") == "2"
    assert summary.field("extra_args") == " ".join(TINY)
    assert summary.curve("charts/episodic_return").steps[-1] == 398  # the last of 16 episodes of 25 steps
    assert (scratch / "t" / "simple_spread__matd3__1" / "log.txt").exists()

    written = path.stat().st_mtime_ns
    again = runner.run_experiment(runs, summaries, scratch, jobs=2, progress=False)
    assert [r.name for r in again.skipped] == ["simple_spread__matd3__1"]
    assert [o.run.name for o in again.failed] == ["no_such_env__matd3__1"]  # a failed run is tried again
    assert again.finished == [] and path.stat().st_mtime_ns == written

    changed = runner.build_runs("t", ["matd3"], ["simple_spread"], [1], extra_args=[*TINY, "--tau", "0.02"])
    with pytest.raises(ValueError, match="was made with the extra arguments"):
        runner.run_experiment(changed, summaries, scratch, progress=False)


@pytest.mark.parametrize("seeds, per_process, packs", [
    ([1, 2, 3, 4, 5], 2, [[1, 2], [3, 4], [5]]),
    ([1, 2, 3], 10, [[1, 2, 3]]),  # more per process than seeds: one pack
    ([1, 2, 3, 4], 1, [[1], [2], [3], [4]]),  # the default: a process per seed
    ([1, 2, 4, 5, 6, 9], 3, [[1, 2], [4, 5, 6], [9]]),  # a pack never spans a gap
    ([7, 3, 1, 2], 4, [[1, 2, 3], [7]]),  # consecutive in value, whatever order they were given in
    ([], 3, []),
])
def test_pack_seeds_cuts_consecutive_seeds_into_packs_of_at_most_p(seeds, per_process, packs):
    assert runner.pack_seeds(seeds, per_process) == packs


def test_a_process_packs_only_runs_that_differ_in_their_seeds_and_are_not_finished(tmp_path):
    summaries = tmp_path / "summaries"
    runs = runner.build_runs("p", ["matd3", "m2atd3"], ["simple_spread"], [1, 2, 3, 4, 5, 6, 7], ["alpha=0.2,0.8"])
    done = [r for r in runs if r.algorithm == "matd3" and r.seed in (3, 6) and r.grid_point == (("alpha", "0.2"),)]
    for run in done:
        runner.summary_path(run, summaries).parent.mkdir(parents=True, exist_ok=True)
        runner.summary_path(run, summaries).write_text("# extra_args: \nkey,step,value,count\n")
    finished, packs = runner.plan(runs, summaries, seeds_per_process=3)
    assert finished == done
    assert [pack.name for pack in packs] == [
        "simple_spread__matd3__1-2__alpha=0.2", "simple_spread__matd3__1-3__alpha=0.8",
        "simple_spread__matd3__4-5__alpha=0.2", "simple_spread__matd3__4-6__alpha=0.8",
        "simple_spread__matd3__7__alpha=0.2", "simple_spread__matd3__7__alpha=0.8",
        "simple_spread__m2atd3__1-3__alpha=0.2", "simple_spread__m2atd3__1-3__alpha=0.8",
        "simple_spread__m2atd3__4-6__alpha=0.2", "simple_spread__m2atd3__4-6__alpha=0.8",
        "simple_spread__m2atd3__7__alpha=0.2", "simple_spread__m2atd3__7__alpha=0.8"]
    packed = [run for pack in packs for run in pack.runs]
    assert len(packed) == len(set(packed)) and set(packed) == set(runs) - set(done)
    assert packs[1].arguments() == ["--env", "simple_spread", "--seed", "1", "--num-seeds", "3", "--alpha", "0.8"]
    assert packs[4].arguments() == runs[12].arguments() == ["--env", "simple_spread", "--seed", "7", "--alpha", "0.2"]
    assert packs[1].metadata() == {"seeds_in_process": "1-3"} and packs[4].metadata() == {}
    with pytest.raises(ValueError, match="--seeds-per-process must be at least 1, got 0"):
        runner.plan(runs, summaries, seeds_per_process=0)


def test_a_pack_writes_each_seed_the_summary_of_a_run_alone_and_resumes_by_seed(tmp_path):
    summaries, scratch = tmp_path / "summaries", tmp_path / "scratch"
    # bins of 50 env steps: the episodes ending at steps 48 and 98 are the warm-up's random actions, before learning
    bin_steps, warm_up_bins = 50, 2
    runs = runner.build_runs("t", ["matd3"], ["simple_spread", "no_such_env"], [1, 2, 3], extra_args=TINY)
    report = runner.run_experiment(runs, summaries, scratch, jobs=2, bin_steps=bin_steps, progress=False,
                                   seeds_per_process=3)

    assert [o.run.seed for o in report.failed] == [1, 2, 3] and {o.run.env for o in report.failed} == {"no_such_env"}
    assert runner.failure_message(report.failed).startswith("FAILED no_such_env__matd3__1-3 seed(s) 1 2 3 (exit code")
    assert [o.run.name for o in report.finished] == [f"simple_spread__matd3__{seed}" for seed in (1, 2, 3)]
    log = (scratch / "t" / "simple_spread__matd3__1-3" / "log.txt").read_text()
    assert "--seed 1 --num-seeds 3" in log.splitlines()[0]
    packed = {seed: read_summary(summaries / "t" / f"simple_spread__matd3__{seed}.csv") for seed in (1, 2, 3)}
    assert [s.field("seed") for s in packed.values()] == ["1", "2", "3"]
    assert {s.field("seeds_in_process") for s in packed.values()} == {"1-3"}
    assert packed[1].wall_seconds_per_run() == pytest.approx(float(packed[1].field("wall_seconds")) / 3, abs=0.1)

    # seed 2 again, alone: the rerun skips seeds 1 and 3 and runs seed 2 as a process of its own
    (summaries / "t" / "simple_spread__matd3__2.csv").unlink()
    spread = [r for r in runs if r.env == "simple_spread"]
    again = runner.run_experiment(spread, summaries, scratch, jobs=2, bin_steps=bin_steps, progress=False,
                                  seeds_per_process=3)
    assert [r.seed for r in again.skipped] == [1, 3] and [o.run.seed for o in again.finished] == [2]
    assert "--num-seeds" not in (scratch / "t" / "simple_spread__matd3__2" / "log.txt").read_text()
    alone = read_summary(summaries / "t" / "simple_spread__matd3__2.csv")
    assert alone.wall_seconds_per_run() == float(alone.field("wall_seconds"))

    # the same header but for the process's own lines, the same curves point for point
    differ = {"wall_seconds", "seeds_in_process"}
    assert set(packed[2].metadata) == set(alone.metadata) | {"seeds_in_process"}
    assert {k: v for k, v in packed[2].metadata.items() if k not in differ} == \
           {k: v for k, v in alone.metadata.items() if k not in differ}
    assert "losses/qf1_values" in alone.curves
    for summary in packed.values():
        assert sorted(summary.curves) == sorted(alone.curves)
        for key, curve in alone.curves.items():
            np.testing.assert_array_equal(summary.curve(key).steps, curve.steps, err_msg=key)
            np.testing.assert_array_equal(summary.curve(key).counts, curve.counts, err_msg=key)
    # before learning, seed 2 of the pack played the very episodes of seed 2 alone (values written to 6 digits)
    warm_up = {seed: s.curve("charts/episodic_return").values[:warm_up_bins] for seed, s in packed.items()}
    np.testing.assert_allclose(warm_up[2], alone.curve("charts/episodic_return").values[:warm_up_bins], rtol=1e-5)
    assert not np.allclose(warm_up[1], warm_up[2], rtol=1e-3) and not np.allclose(warm_up[3], warm_up[2], rtol=1e-3)

    # the figures read the three seeds as any three runs
    result = plots.evaluate_figure(load_summaries(summaries / "t"), plots.FIGURES["fig6"])
    assert result.bands["simple_spread"]["MATD3"].runs == 3


def test_cli_dry_run_lists_runs_and_bad_input_exits_with_the_problem(tmp_path, capsys):
    summaries = tmp_path / "summaries"
    (summaries / "e").mkdir(parents=True)
    run = runner.build_runs("e", ["matd3"], ["simple_spread"], [1])[0]
    (summaries / "e" / f"{run.name}.csv").write_text("# extra_args: \nkey,step,value,count\n")
    assert runner.main(["--experiment", "e", "--algorithms", "matd3", "--envs", "simple_spread", "--seeds", "1", "2",
                        "--summaries", str(summaries), "--dry-run"]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed == ["finished  simple_spread__matd3__1: --env simple_spread --seed 1",
                       "to run    simple_spread__matd3__2: --env simple_spread --seed 2"]
    assert runner.main(["--experiment", "e", "--algorithms", "matd3", "--envs", "simple_spread", "--seeds", "1", "2",
                        "3", "4", "--seeds-per-process", "2", "--summaries", str(summaries), "--dry-run"]) == 0
    assert capsys.readouterr().out.splitlines() == [
        "finished  simple_spread__matd3__1: --env simple_spread --seed 1",
        "to run    simple_spread__matd3__2-3: --env simple_spread --seed 2 --num-seeds 2",
        "to run    simple_spread__matd3__4: --env simple_spread --seed 4"]
    with pytest.raises(SystemExit, match="--seeds-per-process must be at least 1, got 0"):
        runner.main(["--experiment", "e", "--algorithms", "matd3", "--envs", "simple_spread", "--seeds", "1",
                     "--seeds-per-process", "0", "--dry-run"])
    with pytest.raises(SystemExit, match="bad --grid argument 'alpha'"):
        runner.main(["--experiment", "e", "--algorithms", "matd3", "--envs", "simple_spread", "--seeds", "1",
                     "--grid", "alpha", "--dry-run"])
    with pytest.raises(SystemExit):
        runner.main(["--experiment", "e", "--algorithms", "ddpg", "--envs", "simple_spread", "--seeds", "1"])
    assert "invalid choice: 'ddpg'" in capsys.readouterr().err


def test_ray_runs_a_grid_on_a_local_instance(tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=80 * 2**20)
    try:
        runs = runner.build_runs("r", ["matd3"], ["simple_spread", "no_such_env"], [1], extra_args=TINY)
        address = ray.get_runtime_context().gcs_address
        report = runner.run_experiment(runs, tmp_path / "s", tmp_path / "scratch", jobs=2, ray_address=address,
                                       progress=False)
    finally:
        ray.shutdown()
    assert [o.run.env for o in report.finished] == ["simple_spread"]
    assert [o.run.env for o in report.failed] == ["no_such_env"] and "no_such_env" in report.failed[0].log_tail
    assert read_summary(tmp_path / "s" / "r" / "simple_spread__matd3__1.csv").field("experiment") == "r"
