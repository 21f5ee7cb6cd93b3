"""The runner: the argument grid, crash reporting, skipping finished runs, the CLI, and the Ray path, on tiny runs."""

import pytest

from cleanrl_marl import runner
from cleanrl_marl.summaries import read_summary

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


@pytest.mark.parametrize("kwargs, problem", [
    ({"algorithms": ["ddpg"]}, r"unknown algorithm\(s\) \['ddpg'\]"),
    ({"seeds": [1, 1]}, "a seed is repeated"),
    ({"envs": []}, "no env given"),
    ({"experiment": "a/b"}, "bad experiment name 'a/b'"),
    ({"grid": ["alpha=0.5"], "extra_args": ["--alpha", "0.2"]}, r"\['--alpha'\] clash"),
    ({"extra_args": ["--seed=4"]}, r"\['--seed=4'\] clash"),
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
    assert runner.failure_message(failed).startswith("FAILED no_such_env__matd3__1 (exit code")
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
