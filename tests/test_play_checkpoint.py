"""python -m cleanrl_marl.play: a trained team in the tank play tool, headless."""

import numpy as np
import pytest
import torch

from cleanrl_marl import play
from cleanrl_marl.checkpoints import load_checkpoint
from cleanrl_marl.evaluation import evaluate_checkpoint
from tests.test_scripts import TANK_RUN, run_script


@pytest.fixture(scope="module")
def battle_checkpoint(tmp_path_factory):
    folder = tmp_path_factory.mktemp("battle")
    # with the paper's action mask (not the tank default): play must apply it as trained
    run_dir, _ = run_script("matd3", "tank_battle", folder, "--save-model", "--action-mask", *TANK_RUN)
    return run_dir / "matd3.cleanrl_model"


def test_aivai_checkpoint_against_the_bot_plays_the_checkpoints_actions(battle_checkpoint, tmp_path, capsys):
    from tank.recording import load_episode

    record = tmp_path / "battle.npz"
    status = play.main(["aivai", str(battle_checkpoint), "--headless", "--seed", "3", "--max-steps", "30",
                        "--record", str(record)])
    assert status == 0
    episode = load_episode(record)
    assert episode.metadata["action_mask"] is True  # trained with the mask: played with it
    checkpoint = load_checkpoint(battle_checkpoint)
    red = [i for i, team in enumerate(episode.teams) if team == "red"]
    assert [episode.agents[i] for i in red] == checkpoint.agents
    for t in range(episode.num_steps):
        for k, i in enumerate(red):
            if episode.alive[t, i]:
                with torch.no_grad():
                    expected = checkpoint.actors[k](torch.as_tensor(episode.observations[t, i][None]))[0].numpy()
                np.testing.assert_allclose(episode.actions[t, i], expected, atol=1e-6)
    assert "steps" in capsys.readouterr().out


def test_two_checkpoints_play_each_other_and_bad_input_is_refused(battle_checkpoint, tmp_path, capsys):
    assert play.main(["aivai", str(battle_checkpoint), str(battle_checkpoint), "--headless", "--seed", "1",
                      "--max-steps", "10"]) == 0
    with pytest.raises(SystemExit):
        play.main(["pvai", str(battle_checkpoint), str(battle_checkpoint)])
    capsys.readouterr()
    missing = tmp_path / "missing.cleanrl_model"
    assert play.main(["aivai", str(missing)]) == 2
    assert capsys.readouterr().err == f"error: {missing}: no such file\n"


def test_the_shipped_scoring_team_plays_in_the_window_and_collects_points(capsys):
    torch.set_num_threads(2)
    assert play.main(["aivai", "--pretrained", "scoring", "--headless", "--seed", "1", "--max-steps", "20"]) == 0
    assert torch.get_num_threads() == 1  # the default --torch-threads: fast beside a training run
    # its deterministic policy far above random play (about 8) on the evaluation start states
    episodes = evaluate_checkpoint(play.pretrained_path("scoring"), eval_episodes=4, seed=10_000)
    assert episodes.team_return.mean() > 100, episodes.team_return
    with pytest.raises(SystemExit):
        play.main(["aivai", "--pretrained", "duel"])
    assert "ships battle, scoring" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        play.main(["aivai"])
    assert "needs a checkpoint file or --pretrained" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        play.main(["aivai", "--pretrained", "scoring", "--torch-threads", "0"])
    assert "--torch-threads must be at least 1, got 0" in capsys.readouterr().err


def test_pvai_without_a_checkpoint_plays_a_match_against_the_top_level(capsys, monkeypatch):
    assert play.default_opponent_path() == play.level_path(len(play.LEVELS))
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # the window under SDL's dummy driver: the player stands still
    assert play.main(["pvai", "--max-steps", "5", "--fps", "0"]) == 0
    assert "round 1 of 3, 5 steps" in capsys.readouterr().out  # a match of 3 rounds; nobody to press ENTER


def test_the_shipped_battle_team_beats_the_easy_bot():
    episodes = evaluate_checkpoint(play.pretrained_path("battle"), eval_episodes=4, seed=20_000, opponent="bot:easy")
    assert [outcome["winner"] for outcome in episodes.outcomes].count("red") >= 3
