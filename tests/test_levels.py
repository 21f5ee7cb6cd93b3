"""The people's battle as an env id (tank_people_battle) and its difficulty levels (play --level, league level:N)."""

from __future__ import annotations

import dataclasses
import shutil
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from cleanrl_marl import evaluation, play
from cleanrl_marl.checkpoints import load_checkpoint, save_checkpoint
from cleanrl_marl.demonstrations import tank_task_of
from cleanrl_marl.envs import REGISTRY, make_env, tank_task
from cleanrl_marl.evaluation import Evaluation, evaluate_checkpoint, sides_line
from cleanrl_marl.opponents import default_opponent
from tank.env import shipped_scenario
from tank.recording import load_episode
from tank.tasks import TASKS
from tests.test_opponents import ConstantActor, ZeroCritic, write_team
from tests.test_scripts import TANK_RUN, run_script, scalars

ROOT = Path(__file__).resolve().parents[1]
PEOPLE = "tank_people_battle"
# each level's team always asks for its own move, so a game shows which level played: up, right, left (no shot)
LEVEL_MOVES = [(0.0, 1.0, -1.0), (1.0, 0.0, -1.0), (-1.0, 0.0, -1.0)]


def test_the_people_battle_id_has_the_options_of_tank_battle_on_its_own_task():
    people, battle = REGISTRY[PEOPLE], REGISTRY["tank_battle"]
    assert people.module == TASKS["people_battle"].module
    assert dataclasses.replace(people, module=battle.module) == battle  # mirror_blue, mask, scenarios, opponents
    assert tank_task(PEOPLE) is TASKS["people_battle"] and tank_task_of(PEOPLE) is TASKS["people_battle"]
    assert tank_task("simple_spread") is None
    envs = make_env(PEOPLE, 2, opponent="bot:rush,bot:defend", max_cycles=5)
    envs.reset(seed=0)
    assert envs.agents == ["red_0", "red_1", "red_2"]
    envs.close()


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    """A tiny MATD3 run on tank_people_battle (no --opponent: the task's own bot)."""
    run_dir, stdout = run_script("matd3", PEOPLE, tmp_path_factory.mktemp("people"), "--save-model", *TANK_RUN)
    return run_dir, stdout


def test_a_run_on_the_people_battle_trains_evaluates_and_plays(trained_run, tmp_path):
    run_dir, stdout = trained_run
    keys = set(scalars(run_dir).Tags()["scalars"])
    assert {f"eval/{against}{rate}_rate" for against in ("", "bot_easy/", "bot_hard/")
            for rate in ("win", "draw", "loss")} <= keys
    assert f"vs {default_opponent(TASKS['people_battle'])} " in stdout  # the training opponent: the task's bot
    checkpoint_path = run_dir / "matd3.cleanrl_model"
    assert load_checkpoint(checkpoint_path).env_id == PEOPLE
    episodes = evaluate_checkpoint(checkpoint_path, eval_episodes=2, seed=3, opponent="bot:defend")
    assert [outcome["winner"] in ("red", "blue", "draw") for outcome in episodes.outcomes] == [True, True]
    assert (episodes.length <= 40).all()  # the run's --max-cycles: the evaluation plays the run's game
    record = tmp_path / "game.npz"
    assert play.main(["aivai", str(checkpoint_path), "--headless", "--seed", "1", "--max-steps", "6",
                      "--record", str(record)]) == 0
    assert load_episode(record).metadata["task"] == "people_battle"  # the checkpoint's task, not the battle


def test_the_default_opponent_follows_the_task(monkeypatch, tmp_path):
    for name, task in TASKS.items():
        if task.default_opponent is not None:
            assert default_opponent(task) == f"bot:{task.default_opponent}"
    with pytest.raises(ValueError, match="task 'scoring' has no opponent team"):
        default_opponent(TASKS["scoring"])
    # give the people's battle another bot: the evaluation's and the terminal's training opponent follow it
    monkeypatch.setitem(TASKS, "people_battle", dataclasses.replace(TASKS["people_battle"], default_opponent="hard"))
    assert Evaluation(PEOPLE, 2, seed=0).stages == [(0, "bot:hard")]
    assert Evaluation("tank_battle", 2, seed=0).stages == [(0, f"bot:{TASKS['battle'].default_opponent}")]
    team = write_team(tmp_path / "team.cleanrl_model", PEOPLE)
    assert sides_line(team, None, [{"winner": "red"}]) == ("checkpoint (red) vs bot:hard (blue): "
                                                           "won 1 / drawn 0 / lost 0")
    assert evaluation.training_opponent(load_checkpoint(team)) is None  # not the checkpoint's: the task's


@pytest.fixture
def levels(tmp_path, monkeypatch):
    """Three shipped levels of constant teams (LEVEL_MOVES) in a pretrained folder of the test's own."""
    table = []
    for number, move in enumerate(LEVEL_MOVES, 1):
        name = f"level{number}.cleanrl_model"
        write_team(tmp_path / name, PEOPLE, move)
        table.append(play.Level(name, mu=10.0 * number, sigma=1.0 + number / 10,
                                league=f"python -m cleanrl_marl.league level:{number} bot:easy --task people_battle"))
    monkeypatch.setattr(play, "PRETRAINED_DIR", tmp_path)
    monkeypatch.setattr(play, "LEVELS", tuple(table))
    return tmp_path


def red_moves(record: Path) -> set[tuple[float, ...]]:
    """The actions red's living tanks asked for in a recorded game."""
    episode = load_episode(record)
    red = [i for i, team in enumerate(episode.teams) if team == "red"]
    return {tuple(map(float, episode.actions[t, i])) for t in range(episode.num_steps) for i in red
            if episode.alive[t, i]}


@pytest.mark.parametrize("number", [1, 2, 3])
def test_level_n_plays_that_levels_team(levels, number, tmp_path):
    assert play.level_path(number) == levels / f"level{number}.cleanrl_model"
    record = tmp_path / "game.npz"
    assert play.main(["aivai", "--level", str(number), "--headless", "--seed", "2", "--max-steps", "6",
                      "--record", str(record)]) == 0
    assert red_moves(record) == {LEVEL_MOVES[number - 1]}
    assert load_episode(record).metadata["task"] == "people_battle"


def test_pvai_without_a_checkpoint_plays_the_strongest_level_which_drives_the_persons_teammates(levels, tmp_path,
                                                                                                monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # nobody at the keys: the person's tank stands still
    assert play.default_opponent_path() == levels / "level3.cleanrl_model"
    record = tmp_path / "pvai.npz"
    assert play.main(["pvai", "--max-steps", "6", "--fps", "0", "--rounds", "1", "--seed", "4",
                      "--record", str(record)]) == 0
    episode = load_episode(record)
    assert episode.metadata["task"] == "people_battle"
    assert red_moves(record) == {LEVEL_MOVES[2]}
    teammates = {tuple(map(float, episode.actions[t, i])) for i in map(episode.agents.index, ("blue_1", "blue_2"))
                 for t in range(episode.num_steps) if episode.alive[t, i]}
    assert teammates == {LEVEL_MOVES[2]}  # the same team, playing the person's side


def test_while_no_level_ships_pvai_keeps_the_battle_team(monkeypatch, capsys):
    monkeypatch.setattr(play, "LEVELS", ())
    assert play.default_opponent_path() == play.pretrained_path("battle")
    assert list(play.level_numbers()) == []
    assert play.main(["pvai", "--level", "1"]) == 2
    assert capsys.readouterr().err == "error: --level 1: no difficulty levels ship with the project yet\n"


@pytest.mark.parametrize("argv, message", [
    (["pvai", "--level", "9"], "error: --level 9: the levels are 1 (the weakest) to 3 (the strongest): "
                               "1 (mu 10.00, sigma 1.10), 2 (mu 20.00, sigma 1.20), 3 (mu 30.00, sigma 1.30)"),
    (["pvai", "--level", "0"], "error: --level 0: the levels are 1 (the weakest) to 3"),
    (["pvai", "CHECKPOINT", "--level", "2"], "error: --level 2: the level is the checkpoint; give --level or a "
                                             "checkpoint file, not both"),
    (["aivai", "--level", "2", "--pretrained", "battle"], "error: --level 2: the level is the checkpoint; give "
                                                          "--level or --pretrained, not both"),
])
def test_a_level_that_names_no_level_is_a_one_line_error(levels, argv, message, capsys):
    argv = [str(levels / "level1.cleanrl_model") if token == "CHECKPOINT" else token for token in argv]
    assert play.main(argv) == 2
    error = capsys.readouterr().err
    assert error.startswith(message) and error.count("\n") == 1


def test_the_league_plays_the_levels_by_name(levels, tmp_path, capsys):
    pytest.importorskip("openskill")
    from cleanrl_marl import league

    assert league.parse_player("level:2").checkpoint.path == levels / "level2.cleanrl_model"
    assert league.level_players() == ("level:1", "level:2", "level:3")
    out = tmp_path / "league"
    league.main(["level:1", "level:3", "bot:rush", "--task", "people_battle", "--games", "2", "--max-steps", "8",
                 "--out", str(out)])
    table = (out / "league.md").read_text()
    assert "League on people_battle" in table and "| level:1 |" in table and "| level:3 |" in table
    capsys.readouterr()
    for name, message in (("level:9", "error: level:9: the levels are 1 (the weakest) to 3 (the strongest)"),
                          ("level:top", "error: level:top: a level is a number: level:1, level:2, level:3"),
                          ("levle:2", "(did you mean level:2?)")):
        with pytest.raises(SystemExit):
            league.main([name, "bot:easy"])
        error = capsys.readouterr().err
        assert message in error and error.count("\n") == 1


def shipped_table_problems(levels, folder: Path) -> list[str]:
    """What is wrong with a table of levels: each a people's-battle team that ships (actors only) in ``folder``,
    ordered weakest first by rating, with the league command that rated it."""
    problems = []
    for number, level in enumerate(levels, 1):
        path = folder / level.file
        if not path.is_file():
            problems.append(f"level {number}: no file {path}")
            continue
        checkpoint = load_checkpoint(path)
        if checkpoint.env_id != PEOPLE:
            problems.append(f"level {number}: trained on {checkpoint.env_id!r}")
        if set(checkpoint.info["state_dicts"]) != {"actors"}:
            problems.append(f"level {number}: not shipped (benchmark/ship_team.py keeps the actors alone)")
        if not level.league.startswith("python -m cleanrl_marl.league") or "--task people_battle" not in level.league:
            problems.append(f"level {number}: {level.league!r} is no league on the people's battle")
    mus = [level.mu for level in levels]
    if mus != sorted(mus) or len(set(mus)) < len(mus):
        problems.append(f"the levels are not weakest first: mu {mus}")
    return problems


def write_shipped_team(path: Path, env_id: str = PEOPLE) -> Path:
    """A constant team shipped as benchmark/ship_team.py ships one: the actors' state dicts alone."""
    envs = make_env(env_id, 1)
    actors = [ConstantActor(LEVEL_MOVES[0]) for _ in envs.agents]
    args = SimpleNamespace(env=env_id, scenario=None, max_cycles=None, reward_mode=None, action_mask=False)
    save_checkpoint(path, "matd3", args, envs, actors, ZeroCritic(), {"actors": [a.state_dict() for a in actors]})
    envs.close()
    return path


def test_the_table_check_finds_what_is_wrong(tmp_path):
    write_shipped_team(tmp_path / "good.cleanrl_model")
    write_shipped_team(tmp_path / "battle.cleanrl_model", "tank_battle")
    write_team(tmp_path / "unshipped.cleanrl_model", PEOPLE)
    command = "python -m cleanrl_marl.league level:1 level:2 bot:easy --task people_battle"
    good = play.Level("good.cleanrl_model", 20.0, 1.0, command)
    assert shipped_table_problems([good], tmp_path) == []
    assert shipped_table_problems([good, dataclasses.replace(good, file="battle.cleanrl_model", mu=30.0)],
                                  tmp_path) == ["level 2: trained on 'tank_battle'"]
    assert shipped_table_problems([dataclasses.replace(good, file="unshipped.cleanrl_model")], tmp_path) == [
        "level 1: not shipped (benchmark/ship_team.py keeps the actors alone)"]
    assert shipped_table_problems([good, dataclasses.replace(good, mu=10.0)], tmp_path) == [
        "the levels are not weakest first: mu [20.0, 10.0]"]
    assert shipped_table_problems([dataclasses.replace(good, file="gone.cleanrl_model", league="league")],
                                  tmp_path) == [f"level 1: no file {tmp_path / 'gone.cleanrl_model'}"]
    assert shipped_table_problems([dataclasses.replace(good, league="python -m cleanrl_marl.league a b")],
                                  tmp_path) == ["level 1: 'python -m cleanrl_marl.league a b' is no league on the "
                                                "people's battle"]


def test_the_levels_that_ship_are_shipped_people_battle_teams_weakest_first():
    assert shipped_table_problems(play.LEVELS, play.PRETRAINED_DIR) == []


@pytest.fixture
def ship_team(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmark"))
    import ship_team

    yield ship_team
    sys.modules.pop("ship_team", None)


def test_ship_team_ships_a_people_battle_run_made_on_a_copy_of_its_map(ship_team, tmp_path, capsys):
    copy = tmp_path / "my_people_battle.xlsx"
    shutil.copy(shipped_scenario(TASKS["people_battle"].scenario), copy)
    run = write_shipped_team(tmp_path / "run.cleanrl_model")
    info = torch.load(run, weights_only=True)
    info["args"]["scenario"] = str(copy)
    info["state_dicts"]["critics"] = [torch.zeros(3)]
    torch.save(info, run)
    shipped = tmp_path / "level.cleanrl_model"
    ship_team.main([str(run), str(shipped)])
    checkpoint = load_checkpoint(shipped)
    assert checkpoint.args["scenario"] is None and set(checkpoint.info["state_dicts"]) == {"actors"}
    observation = torch.zeros(1, checkpoint.info["observation_sizes"][0])
    np.testing.assert_array_equal(checkpoint.actors[0](observation)[0].numpy(), LEVEL_MOVES[0])
    # trained on another map (the battle's) under the people's battle id: refused, not shipped
    shutil.copy(shipped_scenario(TASKS["battle"].scenario), copy)
    with pytest.raises(SystemExit, match="which is not tank_people_battle's shipped map"):
        ship_team.main([str(run), str(tmp_path / "other.cleanrl_model")])
