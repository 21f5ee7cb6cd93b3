"""--opponent: who drives tank battle's blue team (bots, frozen checkpoints), and the win rates logged."""

import pickle
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from cleanrl_marl import evaluation
from cleanrl_marl.checkpoints import load_checkpoint, save_checkpoint
from cleanrl_marl.envs import make_env
from cleanrl_marl.evaluation import Evaluation, outcome_rates
from cleanrl_marl.opponents import check_schedule, last_stage, parse_opponents, parse_schedule
from tests.test_scripts import TANK_RUN, run_script

STAY_UP = (0.0, 1.0, -1.0)  # joystick up, no shot


class ConstantActor(torch.nn.Module):
    """An actor that always asks for ``action`` (a frozen team that is easy to recognise)."""

    def __init__(self, action):
        super().__init__()
        self.register_buffer("action", torch.tensor(action, dtype=torch.float32))

    def forward(self, obs):
        return self.action.expand(obs.shape[0], -1) + 0.0 * obs[:, :1]


class ZeroCritic(torch.nn.Module):
    def forward(self, joint_obs, joint_actions):
        return joint_actions.sum(-1) * 0.0 + joint_obs[:, 0] * 0.0


def write_team(path, env_id="tank_battle", action=STAY_UP):
    """A weights-only checkpoint of a team whose every tank plays ``action``, trained (nominally) on ``env_id``."""
    envs = make_env(env_id, 1)
    args = SimpleNamespace(env=env_id, scenario=None, max_cycles=None, reward_mode=None, action_mask=False)
    actors = [ConstantActor(action) for _ in envs.agents]
    save_checkpoint(path, "matd3", args, envs, actors, ZeroCritic(), {})
    envs.close()
    return path


@pytest.mark.parametrize("bad", ["bot:medium", "pool:", "easy", "", "bot:easy,,bot:hard"])
def test_a_bad_opponent_is_an_error_naming_the_flag(bad):
    with pytest.raises(ValueError, match="--opponent"):
        parse_opponents(bad)
    with pytest.raises(ValueError, match="--opponent"):
        make_env("tank_battle", 1, opponent=bad)


def test_opponents_are_for_battle_and_pools_must_exist(tmp_path):
    with pytest.raises(ValueError, match="no opponent team"):
        make_env("tank_scoring", 1, opponent="bot:hard")
    with pytest.raises(ValueError, match="does not exist"):
        make_env("tank_battle", 1, opponent=f"pool:{tmp_path / 'missing'}")
    with pytest.raises(ValueError, match="no checkpoints"):
        make_env("tank_battle", 1, opponent=f"pool:{tmp_path}")


def test_env_copies_take_the_opponents_in_turn():
    envs = make_env("tank_battle", 3, opponent="bot:easy,bot:hard")
    assert [env.bot_difficulty for env in envs._backend._envs] == ["easy", "hard", "easy"]
    assert envs.agents == ["red_0", "red_1", "red_2"]


def test_a_pool_team_drives_blue_in_its_mirrored_view(tmp_path):
    write_team(tmp_path / "up.cleanrl_model")
    envs = make_env("tank_battle", 2, opponent=f"pool:{tmp_path}")
    assert envs.agents == ["red_0", "red_1", "red_2"]  # the learner sees red only
    envs.reset(seed=0)
    game = envs._backend._envs[0].env.game
    blue_rows = [tank.row for tank in game.tanks if tank.team == 1]
    for _ in range(4):
        envs.step([np.zeros((2, 3), dtype=np.float32)] * 3)
    # "up" in blue's mirrored view is down the map, toward red; red stood still
    assert all(tank.row > row for tank, row in zip([t for t in game.tanks if t.team == 1], blue_rows))


def test_a_pool_reads_only_weights_only_checkpoints_of_the_same_task(tmp_path):
    pickled = tmp_path / "pickled"
    pickled.mkdir()
    with open(pickled / "team.cleanrl_model", "wb") as file:  # a pickled object: loading it could run code
        pickle.dump({"format": 1, "actors": SimpleNamespace(x=1)}, file)
    with pytest.raises(ValueError, match="refused"):
        make_env("tank_battle", 1, opponent=f"pool:{pickled}")
    scoring = tmp_path / "scoring"
    scoring.mkdir()
    write_team(scoring / "scorer.cleanrl_model", env_id="tank_scoring")
    with pytest.raises(ValueError, match="trained on 'tank_scoring'"):
        make_env("tank_battle", 1, opponent=f"pool:{scoring}")


def test_a_pool_sees_checkpoints_that_appear_during_a_run(tmp_path):
    write_team(tmp_path / "a.cleanrl_model")
    envs = make_env("tank_battle", 1, opponent=f"pool:{tmp_path}")
    pool = envs._backend._envs[0].pool
    assert len(pool._teams) == 1
    write_team(tmp_path / "b.cleanrl_model", action=(0.0, -1.0, 1.0))
    envs.reset(seed=1)  # the next episode draws from both
    assert len(pool._teams) == 2


def test_outcome_rates_count_red_s_wins_draws_and_losses():
    outcomes = [{"winner": "red"}, {"winner": "blue"}, {"winner": "draw"}, {"winner": "red"}]
    assert outcome_rates(outcomes) == {"win_rate": 0.5, "draw_rate": 0.25, "loss_rate": 0.25}
    assert outcome_rates([None, None]) is None  # MPE
    assert outcome_rates([{"winner": None, "reason": "time_up"}]) is None  # scoring


class Recorder:
    def __init__(self):
        self.scalars = {}

    def add_scalar(self, tag, value, step):
        self.scalars[tag] = value


def test_evaluation_logs_win_draw_and_loss_rates_against_each_bot(tmp_path):
    write_team(tmp_path / "up.cleanrl_model")
    team = load_checkpoint(tmp_path / "up.cleanrl_model")
    writer = Recorder()
    evaluate = Evaluation("tank_battle", 2, seed=5, max_cycles=30)
    evaluate(team.policy(), writer, 100)
    tags = set(writer.scalars)
    for prefix in ("eval", "eval/bot_easy", "eval/bot_hard"):
        assert {f"{prefix}/win_rate", f"{prefix}/draw_rate", f"{prefix}/loss_rate"} <= tags
        rates = [writer.scalars[f"{prefix}/{key}"] for key in ("win_rate", "draw_rate", "loss_rate")]
        assert sum(rates) == pytest.approx(1.0)
    assert writer.scalars["eval/win_rate"] == writer.scalars["eval/bot_easy/win_rate"]  # the default opponent
    assert "bot:easy" in evaluate.envs and len(evaluate.envs) == 2  # the training opponent not played twice
    evaluate.close()
    scoring = Recorder()
    Evaluation("tank_scoring", 1, seed=5, max_cycles=5)(lambda obs: [np.zeros((1, 3), np.float32)] * 3, scoring, 1)
    assert set(scoring.scalars) == {"eval/episodic_return"}


def test_evaluation_cli_plays_a_checkpoint_against_another(tmp_path, capsys):
    write_team(tmp_path / "red.cleanrl_model")
    write_team(tmp_path / "blue.cleanrl_model", action=(0.0, 0.0, 1.0))
    evaluation.main([str(tmp_path / "red.cleanrl_model"), "--episodes", "2", "--opponent",
                     str(tmp_path / "blue.cleanrl_model")])
    assert f"checkpoint (red) vs {tmp_path / 'blue.cleanrl_model'} (blue): won " in capsys.readouterr().out
    with pytest.raises(SystemExit):
        evaluation.main([str(tmp_path / "red.cleanrl_model"), "--opponent", "bot:medium"])
    assert "--opponent" in capsys.readouterr().err


def test_a_script_trains_on_a_curriculum_that_ends_against_its_own_checkpoints(tmp_path):
    pool = tmp_path / "pool"
    pool.mkdir()
    write_team(pool / "up.cleanrl_model")
    # TINY_RUN: 600 steps on 2 copies; a checkpoint at 300, the copies play pool:self from their step 151 on
    curriculum = f"bot:hard,pool:{pool} bot:easy,pool:self@302"
    run_dir, _ = run_script("matd3", "tank_battle", tmp_path, "--save-model", "--opponent", curriculum,
                            "--checkpoint-interval", "300", *TANK_RUN)
    assert (run_dir / "checkpoints" / "step_300.cleanrl_model").is_file()
    checkpoint = load_checkpoint(run_dir / "matd3.cleanrl_model")
    assert checkpoint.args["opponent"] == curriculum
    # evaluated against its last stage by default (pool:self left out), or against another
    assert len(evaluation.evaluate_checkpoint(run_dir / "matd3.cleanrl_model", 2).outcomes) == 2
    stats = evaluation.evaluate_checkpoint(run_dir / "matd3.cleanrl_model", 2, opponent=f"pool:{pool}")
    assert all(outcome["winner"] in ("red", "blue", "draw") for outcome in stats.outcomes)


def opponents_of(envs):
    """Each copy's current opponent: a bot's difficulty, or "pool"."""
    return [getattr(env, "bot_difficulty", None) or "pool" for env in (e.env for e in envs._backend._envs)]


def test_a_curriculum_changes_each_copy_s_opponent_at_its_first_episode_start_after_the_step(tmp_path):
    envs = make_env("tank_battle", 2, opponent="bot:easy bot:hard,bot:easy@20", max_cycles=6)
    envs.reset(seed=3)
    seen = []
    for _ in range(18):
        seen.append(opponents_of(envs))
        envs.step([np.zeros((2, 3), dtype=np.float32)] * 3)
    # step 20 of the run is step 10 of each copy; its episodes of 6 steps start again at 6, 12, 18
    assert seen[11] == ["easy", "easy"] and seen[12] == ["hard", "easy"] == seen[17]


def test_a_curriculum_plays_its_first_stage_as_that_opponent_alone_until_the_next_stage():
    staged = make_env("tank_battle", 2, opponent="bot:easy,bot:hard bot:hard@1000", max_cycles=6)
    alone = make_env("tank_battle", 2, opponent="bot:easy,bot:hard", max_cycles=6)
    rng = np.random.default_rng(0)
    for a, b in zip(staged.reset(seed=5), alone.reset(seed=5)):
        np.testing.assert_array_equal(a, b)
    for _ in range(20):  # three episodes of each copy: the resets too
        actions = [rng.uniform(-1, 1, (2, 3)).astype(np.float32) for _ in range(3)]
        for a, b in zip(staged.step(actions)[:4], alone.step(actions)[:4]):
            for x, y in zip(a, b):
                np.testing.assert_array_equal(x, y)


def test_a_curriculum_repeats_under_a_seed_and_its_pool_self_is_the_run_s_folder(tmp_path):
    def run():
        envs = make_env("tank_battle", 2, opponent="bot:hard pool:self@8", max_cycles=5, own_checkpoints=str(tmp_path))
        observations = [envs.reset(seed=7)]
        for _ in range(12):
            observations.append(envs.step([np.full((2, 3), 0.5, dtype=np.float32)] * 3)[0])
        return opponents_of(envs), observations

    write_team(tmp_path / "step_4.cleanrl_model")  # written by the run before the stage begins
    (first_opponents, first), (_, second) = run(), run()
    assert first_opponents == ["pool", "pool"]
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="pool:self"):
        make_env("tank_battle", 1, opponent="bot:hard pool:self@8")  # outside a training run


@pytest.mark.parametrize("bad, problem", [
    ("bot:easy@0", "first stage starts at step 0"),
    ("bot:easy bot:hard", "needs @STEP"),
    ("bot:easy bot:hard@soon", "needs @STEP"),
    ("bot:easy bot:hard@100 bot:easy@50", "increasing steps"),
    ("bot:easy bot:medium@100", "unknown opponent 'bot:medium'; valid: bot:easy, bot:hard"),
])
def test_a_bad_curriculum_is_an_error_naming_the_flag_and_the_problem(bad, problem):
    with pytest.raises(ValueError, match=f"--opponent.*{problem}"):
        parse_schedule(bad)


def test_pool_self_needs_a_checkpoint_written_before_its_stage():
    check_schedule("bot:easy pool:self@20008", checkpoint_interval=20000, num_envs=8)
    with pytest.raises(ValueError, match="--checkpoint-interval"):
        check_schedule("bot:easy pool:self@20008", checkpoint_interval=0, num_envs=8)
    with pytest.raises(ValueError, match="from 20008 on"):
        check_schedule("bot:easy pool:self@20000", checkpoint_interval=20000, num_envs=8)
    with pytest.raises(ValueError, match="before the first checkpoint"):
        check_schedule("bot:hard,pool:self", checkpoint_interval=20000, num_envs=8)


def test_a_checkpoint_is_evaluated_by_default_against_its_curriculum_s_last_stage(tmp_path):
    assert last_stage("bot:easy bot:hard,pool:self@100") == "bot:hard"
    assert last_stage("bot:easy pool:self@100") is None
    assert last_stage(f"bot:hard,pool:{tmp_path}") == f"bot:hard,pool:{tmp_path}"


def test_evaluation_plays_the_curriculum_s_stage_of_the_evaluation_step():
    policy = lambda obs: [np.zeros((2, 3), np.float32)] * 3  # noqa: E731
    evaluate = Evaluation("tank_battle", 2, seed=5, max_cycles=20, opponent="bot:easy bot:hard@100")
    early, late = Recorder(), Recorder()
    evaluate(policy, early, 50)
    evaluate(policy, late, 100)
    assert early.scalars["eval/win_rate"] == early.scalars["eval/bot_easy/win_rate"]
    assert late.scalars["eval/win_rate"] == late.scalars["eval/bot_hard/win_rate"]
    assert sorted(evaluate.envs) == ["bot:easy", "bot:hard"]  # each played once per evaluation
    evaluate.close()
