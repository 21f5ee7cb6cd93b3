"""The command line tells the truth: one-line errors for bad flags, the env's defaults in --help, and the
evaluation lines a training run prints."""

import importlib
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from cleanrl_marl import evaluation
from cleanrl_marl.cli import parse_args
from cleanrl_marl.flags import close_match
from cleanrl_marl.envs import REGISTRY
from cleanrl_marl.evaluation import Evaluation
from tests.test_opponents import Recorder, write_team
from tests.test_scripts import ROOT, run_script

EVALUATION_LINE = re.compile(r"^global_step=(\d+), eval/episodic_return=(-?\d+\.\d+)(.*)$", re.MULTILINE)
OUTCOMES = r"won (\d+) / drawn (\d+) / lost (\d+)"


def run(script, *argv, cwd):
    return subprocess.run([sys.executable, str(ROOT / "cleanrl_marl" / f"{script}.py"), *argv], cwd=cwd,
                          capture_output=True, text=True, timeout=120, env={**os.environ, "SDL_VIDEODRIVER": "dummy"})


def assert_one_line_error(stderr, *fragments):
    assert "Traceback" not in stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("error: "), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


@pytest.mark.parametrize("argv, fragments", [
    (["--env", "tank_scorin"], ["--env", "'tank_scorin'", "(did you mean tank_scoring?)", "valid: simple_spread"]),
    (["--env", "tank_battle", "--opponent", "bot:medium"], ["--opponent", "'bot:medium'", "valid: bot:easy, bot:hard"]),
    (["--env", "tank_scoring", "--scenario", "missing.xlsx"], ["--scenario", "missing.xlsx"]),
])
def test_a_bad_flag_of_a_script_is_one_line_and_exit_status_2(argv, fragments, tmp_path):
    result = run("matd3", *argv, cwd=tmp_path)
    assert result.returncode == 2
    assert_one_line_error(result.stderr, *fragments)
    assert not (tmp_path / "runs").exists(), "a refused command line leaves no run folder"


def parse(script, argv):
    module = importlib.import_module(f"cleanrl_marl.{script}")
    return parse_args(module.Args, script, argv)


def refused(script, argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        parse(script, argv)
    assert exit_info.value.code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize("argv, fragments", [
    (["--env", "simple_sprad"], ["--env", "unknown env id 'simple_sprad'", "(did you mean simple_spread?)"]),
    (["--env", "tank_battle", "--opponent", "bot:hrad"], ["--opponent", "(did you mean bot:hard?)"]),
    (["--env", "tank_battle", "--opponent", "bot:easy bot:hard@soon"], ["--opponent", "needs @STEP"]),
    (["--env", "tank_battle", "--opponent", "bot:easy pool:self@100"], ["--opponent", "--checkpoint-interval"]),
    (["--env", "simple_spread", "--opponent", "bot:easy"], ["--opponent", "'simple_spread'", "tank_battle"]),
    (["--env", "simple_spread", "--scenario", "map.xlsx"], ["--scenario", "'simple_spread'", "tank_scoring"]),
    (["--mpe-backend", "batchd"], ["--mpe-backend", "'batchd'", "(did you mean batched?)", "valid: batched, mpe2"]),
    (["--reward-mode", "team"], ["--reward-mode", "'team'", "valid: sum, shared, individual"]),
    (["--batch-size", "0"], ["--batch-size must be positive, got 0"]),
    (["--actor-learning-rate", "nan"], ["--actor-learning-rate must be positive, got nan"]),
    (["--max-cycles", "0"], ["--max-cycles must be positive, got 0"]),
    (["--gamma", "1.5"], ["--gamma must be in [0, 1], got 1.5"]),
    (["--env", "mpe2.no_such_task_v0"], ["--env", "mpe2.no_such_task_v0"]),
])
def test_every_kind_of_bad_value_is_one_line_naming_the_flag(argv, fragments, capsys):
    assert_one_line_error(refused("matd3", argv, capsys), *fragments)


def test_what_a_flag_names_is_checked_before_the_run(tmp_path, capsys):
    """--scenario and --opponent pool:DIR name files: read at parse time, so make_env fails on no flag later."""
    not_a_workbook = tmp_path / "notes.xlsx"
    not_a_workbook.write_text("a text file")
    assert_one_line_error(refused("m2atd3", ["--env", "tank_scoring", "--scenario", str(not_a_workbook)], capsys),
                          "--scenario", str(not_a_workbook))
    assert_one_line_error(refused("m2atd3", ["--env", "tank_battle", "--opponent", f"pool:{tmp_path}"], capsys),
                          "--opponent", "no checkpoints")
    write_team(tmp_path / "scoring.cleanrl_model", env_id="tank_scoring")
    assert_one_line_error(refused("m2atd3", ["--env", "tank_battle", "--opponent", f"pool:{tmp_path}"], capsys),
                          "--opponent", "scoring.cleanrl_model", "'tank_scoring'")
    write_team(tmp_path / "pool" / "team.cleanrl_model")
    args = parse("m2atd3", ["--env", "tank_battle", "--opponent", f"bot:easy pool:{tmp_path / 'pool'}@100"])
    assert args.opponent == f"bot:easy pool:{tmp_path / 'pool'}@100"


def test_a_value_of_the_wrong_type_is_tyro_s_error_naming_flag_and_value(capsys):
    err = refused("matd3", ["--seed", "abc"], capsys)
    assert "Traceback" not in err and "--seed" in err and "'abc'" in err


def test_close_match_suggests_only_a_close_value():
    assert close_match("tank_scorin", REGISTRY) == " (did you mean tank_scoring?)"
    assert close_match("bot:medium", ["bot:easy", "bot:hard"]) == ""


def help_text(script, argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        parse(script, argv)
    assert exit_info.value.code == 0
    return " ".join(capsys.readouterr().out.split())


def test_help_says_whose_defaults_it_shows_and_what_the_other_envs_change(capsys):
    mpe = help_text("m2atd3", ["--help"], capsys)
    assert "Defaults shown are for --env simple_spread (the default env)" in mpe
    assert "`--env tank_scoring --help`" in mpe
    changed = re.search(r"Other envs change: (.*?) \(tank_scoring, tank_battle, tank_people_battle\); "
                        r"--alpha \(tank_scoring\)\.", mpe)
    assert changed, mpe
    assert {"--total-timesteps", "--batch-size", "--hidden-dim"} <= set(changed.group(1).split(", "))
    assert "(default: 1500000)" in mpe and "(default: 0.5)" in mpe  # total steps and alpha of MPE
    tank = help_text("m2atd3", ["--env", "tank_scoring", "--help"], capsys)
    assert "Defaults shown are for --env tank_scoring;" in tank
    assert "(default: 120000)" in tank and "(default: 0.8)" in tank
    assert help_text("m2atd3", ["--help", "--env=tank_scoring"], capsys) == tank  # either spelling, either order


def test_a_training_run_prints_one_line_per_evaluation(tmp_path):
    # the smoke runs' settings: 600 steps on 2 copies, an evaluation at step 400
    _, stdout = run_script("matd3", "simple_spread", tmp_path)
    lines = EVALUATION_LINE.findall(stdout)
    assert [(int(step), rest) for step, _, rest in lines] == [(398, "")]  # 400 env steps done: global_step 398
    assert np.isfinite(float(lines[0][1]))


def test_a_battle_evaluation_prints_the_outcomes_against_each_opponent(capsys):
    policy = lambda obs: [np.zeros((2, 3), np.float32)] * 3  # noqa: E731
    evaluate = Evaluation("tank_battle", 2, seed=5, max_cycles=20, opponent="bot:hard")
    writer = Recorder()
    evaluate(policy, writer, 100)
    evaluate.close()
    (line,) = capsys.readouterr().out.splitlines()
    match = re.fullmatch(rf"global_step=100, eval/episodic_return=(-?\d+\.\d+), "
                         rf"vs bot:hard {OUTCOMES}, vs bot:easy {OUTCOMES}", line)
    assert match, line
    assert float(match.group(1)) == pytest.approx(writer.scalars["eval/episodic_return"], abs=0.01)
    hard = [int(n) for n in match.groups()[1:4]]
    assert sum(hard) == 2 and hard[0] / 2 == writer.scalars["eval/win_rate"]


def test_the_evaluation_command_says_which_side_the_checkpoint_plays(tmp_path, capsys):
    write_team(tmp_path / "red.cleanrl_model")
    evaluation.main([str(tmp_path / "red.cleanrl_model"), "--episodes", "2", "--opponent", "bot:hard"])
    out = capsys.readouterr().out
    match = re.search(rf"^checkpoint \(red\) vs bot:hard \(blue\): {OUTCOMES}$", out, re.MULTILINE)
    assert match and sum(int(n) for n in match.groups()) == 2, out
    lengths = re.search(r"^episode length: median (\d+\.?\d*) steps \(shortest (\d+), longest (\d+)\)$", out, re.MULTILINE)
    assert lengths and 1 <= int(lengths.group(2)) <= float(lengths.group(1)) <= int(lengths.group(3)), out
    evaluation.main([str(tmp_path / "red.cleanrl_model"), "--episodes", "2"])  # the checkpoint's own opponent
    assert re.search(rf"^checkpoint \(red\) vs bot:easy \(blue\): {OUTCOMES}$", capsys.readouterr().out, re.MULTILINE)


def test_a_scoring_episode_ends_with_time_up_and_the_score():
    from tank.episode import EpisodeResult
    from tank.summary import episode_summary

    result = EpisodeResult(steps=500, returns={"red_0": 2.5}, team_scores=(2.5, 0.0), winner=None, completed=True,
                           episode=None, reason="time_up")
    first, score = episode_summary(result, [0]).splitlines()
    assert first == "episode 500 steps: time up" and score == "  red: score 2.50 (red_0 2.50)"
