"""Every checkpoint file the CLI opens loads, or is one clear error naming the file, before torch.export sees it;
and the flags that pick an evaluation's opponent mean what they say."""

import inspect
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from cleanrl_marl import matd3, play
from cleanrl_marl.checkpoints import ENV_OPTIONS, CheckpointError, load_checkpoint, run_checkpoints, run_env_options
from cleanrl_marl.envs import make_env
from cleanrl_marl.evaluation import evaluate_checkpoint, make_eval_env
from tank.env import shipped_scenario

ROOT = Path(__file__).resolve().parents[1]
SCORING, BATTLE = play.pretrained_path("scoring"), play.pretrained_path("battle")


def bad_file(kind: str, folder: Path) -> tuple[Path, str]:
    """A file that is not a usable checkpoint, and the words its error must hold."""
    path = folder / f"{kind}.cleanrl_model"
    if kind == "text":
        path.write_text("these are not the weights you are looking for\n")
        return path, "a text file"
    if kind == "empty":
        path.write_bytes(b"")
        return path, "empty file (0 bytes)"
    if kind == "workbook":  # a zip archive, but a spreadsheet's
        shutil.copy(shipped_scenario("duel.xlsx"), path)
        return path, ".xlsx workbook, not a checkpoint"
    if kind == "truncated":  # the first half of a real checkpoint
        data = SCORING.read_bytes()
        path.write_bytes(data[: len(data) // 2])
        return path, "cut short"
    if kind == "damaged":  # plain values, but not --save-model's
        info = torch.load(SCORING, weights_only=True)
        torch.save({**info, "observation_sizes": [3827], "actor_programs": "none"}, path)
        return path, "damaged: observation_sizes, actor_programs"
    if kind == "folder":
        path.mkdir()
        return path, "not a file"
    if kind == "missing":
        return path, "no such file"
    raise ValueError(kind)


BAD_KINDS = ["text", "empty", "workbook", "truncated", "damaged", "folder", "missing"]


@pytest.mark.parametrize("kind", BAD_KINDS)
def test_a_file_that_is_not_a_checkpoint_is_an_error_naming_the_file_and_what_it_is(kind, tmp_path):
    path, problem = bad_file(kind, tmp_path)
    with pytest.raises(CheckpointError) as raised:
        load_checkpoint(path)
    assert str(raised.value).startswith(f"{path}: ") and problem in str(raised.value)
    assert raised.value.path == path


@pytest.mark.parametrize("kind", ["text", "empty", "workbook", "truncated", "damaged", "missing"])
def test_the_evaluation_cli_prints_one_line_and_exits_2_on_a_bad_file(kind, tmp_path):
    path, problem = bad_file(kind, tmp_path)
    result = subprocess.run([sys.executable, "-m", "cleanrl_marl.evaluation", str(path)], capture_output=True,
                            text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 2
    assert result.stderr.splitlines() == [result.stderr.strip()], result.stderr  # one line
    assert result.stderr.startswith(f"error: {path}: ") and problem in result.stderr
    assert "Traceback" not in result.stderr and result.stdout == ""


def test_the_play_cli_prints_one_line_and_exits_2_on_a_bad_file(tmp_path):
    path, problem = bad_file("truncated", tmp_path)
    result = subprocess.run([sys.executable, "-m", "cleanrl_marl.play", "aivai", str(path), "--headless"],
                            capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.startswith(f"error: {path}: ") and problem in result.stderr
    assert len(result.stderr.splitlines()) == 1, result.stderr


def test_a_bad_file_in_a_pool_is_named(tmp_path):
    shutil.copy(BATTLE, tmp_path / "good.cleanrl_model")
    path, problem = bad_file("text", tmp_path)
    with pytest.raises(CheckpointError, match=f"^{path}: {problem}"):
        make_env("tank_battle", 1, opponent=f"pool:{tmp_path}")


def with_args(source: Path, path: Path, **changes) -> Path:
    """A copy of the checkpoint ``source`` whose recorded run arguments are changed (still plain values)."""
    info = torch.load(source, weights_only=True)
    torch.save({**info, "args": {**info["args"], **changes}}, path)
    return path


def test_a_checkpoint_whose_scenario_changed_is_refused_before_its_programs_load(tmp_path):
    # the scoring team's map replaced by a workbook of other observation sizes (the paper's scoring map)
    shutil.copy(shipped_scenario("scoring_paper.xlsx"), tmp_path / "map.xlsx")
    checkpoint = load_checkpoint(with_args(SCORING, tmp_path / "team.cleanrl_model", scenario=str(tmp_path / "map.xlsx")))
    with pytest.raises(CheckpointError, match=r"team.cleanrl_model: trained on 3 agents of observation sizes "
                                              r"\[3827, 3827, 3827\].* has \[3816, 3816, 3816\]"):
        make_eval_env(checkpoint, 1)
    assert "actors" not in vars(checkpoint) and "critic_1" not in vars(checkpoint)  # no torch.export call yet
    result = subprocess.run([sys.executable, "-m", "cleanrl_marl.evaluation", str(checkpoint.path)],
                            capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 2 and len(result.stderr.splitlines()) == 1
    assert "Guard" not in result.stderr and "Traceback" not in result.stderr
    gone = load_checkpoint(with_args(SCORING, tmp_path / "gone.cleanrl_model", scenario=str(tmp_path / "gone.xlsx")))
    with pytest.raises(CheckpointError, match="gone.cleanrl_model: trained on the scenario .*gone.xlsx, which is not there"):
        make_eval_env(gone, 1)
    with pytest.raises(CheckpointError, match="gone.cleanrl_model: trained on the scenario"):
        play.check_drivers({"red": gone})


def test_a_checkpoint_of_another_env_is_refused_as_a_team_in_play():
    with pytest.raises(CheckpointError, match=f"{SCORING}: trained on 'tank_scoring'; the game is 'tank_battle'"):
        play.check_drivers({"red": load_checkpoint(BATTLE), "blue": load_checkpoint(SCORING)})
    play.check_drivers({"red": load_checkpoint(BATTLE), "blue": load_checkpoint(BATTLE)})


def test_a_team_checkpoint_is_checked_against_its_own_side_of_the_game():
    battle = load_checkpoint(BATTLE)
    red = list(battle.info["observation_sizes"]), list(battle.info["action_sizes"])
    agents = ["red_0", "red_1", "red_2", "blue_0", "blue_1", "blue_2"]
    battle.check_fits_team("a game", "red", agents, red[0] + [7, 7, 7], red[1] + [2, 2, 2])
    with pytest.raises(CheckpointError, match=r"a game has \[7, 7, 7\] and \[2, 2, 2\]"):
        battle.check_fits_team("a game", "blue", agents, red[0] + [7, 7, 7], red[1] + [2, 2, 2])


def test_an_empty_opponent_is_an_error_not_the_easy_bot():
    with pytest.raises(ValueError, match="--opponent '': empty"):
        evaluate_checkpoint(BATTLE, 1, opponent="")
    with pytest.raises(ValueError, match="--opponent ' ': empty"):
        evaluate_checkpoint(BATTLE, 1, opponent=" ")


def test_a_curriculum_given_to_an_evaluation_is_an_error():
    with pytest.raises(ValueError, match="--opponent 'bot:easy bot:hard@100': a curriculum .* is for training; "
                                         "an evaluation plays one opponent: give one stage, e.g. 'bot:hard'"):
        evaluate_checkpoint(BATTLE, 1, opponent="bot:easy bot:hard@100")


@pytest.mark.parametrize("stored, problem", [("bot:medium", "unknown opponent 'bot:medium'"),
                                             ("pool:nowhere", "pool folder 'nowhere' does not exist"),
                                             ("bot:easy bot:hard@soon", "needs @STEP")])
def test_a_bad_training_opponent_is_the_checkpoint_s_error_not_a_flag_s(stored, problem, tmp_path):
    path = with_args(BATTLE, tmp_path / "team.cleanrl_model", opponent=stored)
    with pytest.raises(CheckpointError) as raised:
        evaluate_checkpoint(path, 1)
    message = str(raised.value)
    assert message.startswith(f"{path}: its training opponent ") and problem in message
    assert "choose one with --opponent" in message and "--opponent '" not in message
    # an opponent given on the command line is played instead
    assert len(evaluate_checkpoint(path, 1, opponent="bot:hard").outcomes) == 1


def test_the_env_options_a_checkpoint_records_are_the_scripts_make_env_options():
    """One list turns a run's Args into its env: every name is an Args field and a make_env option."""
    fields = vars(matd3.Args())
    assert set(ENV_OPTIONS) <= set(fields)
    assert set(ENV_OPTIONS) <= set(inspect.signature(make_env).parameters)
    assert run_env_options(fields) == {name: fields[name] for name in ENV_OPTIONS}
    assert run_env_options({"env": "simple_spread", "max_cycles": 7}) == {"max_cycles": 7}  # an older checkpoint
    shipped = load_checkpoint(SCORING)
    assert run_env_options(shipped.args)["action_mask"] is False and shipped.env_id == "tank_scoring"


def test_a_runs_checkpoints_come_in_step_order_from_the_first_step_asked(tmp_path):
    folder = tmp_path / "checkpoints"
    folder.mkdir()
    for name in ["step_100000.cleanrl_model", "step_20000.cleanrl_model", "step_60000.cleanrl_model",
                 "step_80000.cleanrl_model", "notes.txt", "step_40000.cleanrl_model.tmp"]:
        (folder / name).write_bytes(b"")
    found = run_checkpoints(tmp_path, from_step=60_000)
    assert [step for step, _ in found] == [60_000, 80_000, 100_000]  # numeric order, not the names'
    assert [path.name for _, path in found] == ["step_60000.cleanrl_model", "step_80000.cleanrl_model",
                                                "step_100000.cleanrl_model"]


def test_a_run_without_checkpoints_is_named_in_the_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="no checkpoints/ folder"):
        run_checkpoints(tmp_path)
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "step_20000.cleanrl_model").write_bytes(b"")
    with pytest.raises(FileNotFoundError, match="from step 60000 on"):
        run_checkpoints(tmp_path, from_step=60_000)
