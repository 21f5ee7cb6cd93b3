"""pvai's teammates: who drives the person's other tanks (cleanrl_marl.play --teammates, tank.lineup)."""

import numpy as np
import pytest
import torch

from cleanrl_marl import play
from cleanrl_marl.checkpoints import load_checkpoint
from tank import battle_v0
from tank.controllers import BotController, MapFrameController, PolicyController
from tank.lineup import KeysInMapFrame, TeamPolicies, build_controllers
from tank.window import key_legend

BLUE = ["blue_0", "blue_1", "blue_2"]


@pytest.fixture(scope="module")
def battle_team():
    return load_checkpoint(play.pretrained_path("battle"))


def _actor_action(checkpoint, index, observation):
    with torch.no_grad():
        return checkpoint.actors[index](torch.as_tensor(observation, dtype=torch.float32)[None])[0].numpy()


def test_pvai_teammates_default_to_the_opponents_team_playing_the_persons_mirrored_side(battle_team, tmp_path,
                                                                                        capsys, monkeypatch):
    from tank.recording import load_episode

    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # nobody at the keys: the person's tank stands still
    record = tmp_path / "pvai.npz"
    assert play.main(["pvai", "--pretrained", "battle", "--max-steps", "8", "--fps", "0", "--rounds", "1", "--seed",
                      "4", "--record", str(record)]) == 0
    capsys.readouterr()
    episode = load_episode(record)
    assert episode.metadata["mirror_blue"] is True
    moved = 0
    for k, agent in enumerate(BLUE):
        i = episode.agents.index(agent)
        for t in range(episode.num_steps):
            if not episode.alive[t, i]:
                continue
            if k == 0:  # the person's tank: no keys pressed
                np.testing.assert_array_equal(episode.actions[t, i], [0.0, 0.0, -1.0])
            else:  # tank k by the battle team's actor k, on blue's mirrored view
                expected = _actor_action(battle_team, k, episode.observations[t, i])
                np.testing.assert_allclose(episode.actions[t, i], expected, atol=1e-6)
                moved += 1
    assert moved > 0


def test_checkpoint_teammates_act_on_the_mirrored_view_and_the_keys_steer_by_the_map(battle_team):
    env = battle_v0.parallel_env(controlled_teams=("red", "blue"), mirror_blue=True)
    factory = play.checkpoint_policy_factory(battle_team, "battle team")
    controllers, (human,) = build_controllers(env, mode="pvb", human_team="blue", seed=1,
                                              policies={"red": (factory, "battle team")},
                                              teammate_policy=(factory, "battle team"))
    observations, _ = env.reset(seed=3)
    assert all(isinstance(controllers[agent], KeysInMapFrame) for agent in BLUE)
    assert isinstance(human.teammates, TeamPolicies)
    assert all(isinstance(controllers[f"red_{k}"], PolicyController) for k in range(3))
    for k, agent in enumerate(BLUE[1:], start=1):
        np.testing.assert_allclose(controllers[agent].act(agent, observations[agent], env.game),
                                   _actor_action(battle_team, k, observations[agent]), atol=1e-6)
    human.key_down(human.scheme.up[0], env.game)  # up on the map is down in blue's mirrored frame
    assert controllers["blue_0"].act("blue_0", observations["blue_0"], env.game)[1] == -1.0
    assert "Your other tanks: policy:battle team" in key_legend([human])


def test_bot_teammates_are_the_named_bot_through_the_mirror(battle_team):
    env = battle_v0.parallel_env(controlled_teams=("red", "blue"), mirror_blue=True)
    factory = play.checkpoint_policy_factory(battle_team)
    controllers, (human,) = build_controllers(env, mode="pvb", human_team="blue", seed=1, teammates="bot:hard",
                                              policies={"red": (factory, "battle team")})
    observations, _ = env.reset(seed=3)
    assert isinstance(human.teammates, MapFrameController) and human.teammates.inner.difficulty == "hard"
    same_bot = MapFrameController(BotController("hard", 1 * 2 + 1 + 1))  # lineup's seed for blue's bot
    for agent in BLUE[1:]:
        np.testing.assert_array_equal(controllers[agent].act(agent, observations[agent], env.game),
                                      same_bot.act(agent, observations[agent], env.game))
    assert "Your other tanks: bot:hard" in key_legend([human])
    with pytest.raises(ValueError, match="--teammates bot:hrad: one of bot, idle, bot:easy"):
        build_controllers(env, mode="pvb", human_team="blue", teammates="bot:hrad")


def test_bad_teammates_are_refused_in_one_line(capsys, tmp_path):
    assert play.main(["pvai", "--teammates", "bot:esay"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and error.startswith("error: --teammates: bot:esay: ")
    assert "(did you mean bot:easy?)" in error
    # another game's team
    assert play.main(["pvai", "--pretrained", "battle", "--teammates", str(play.pretrained_path("scoring"))]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "trained on 'tank_scoring'; the game is 'tank_battle'" in error
    missing = tmp_path / "missing.cleanrl_model"
    assert play.main(["pvai", "--teammates", str(missing)]) == 2
    assert capsys.readouterr().err == f"error: {missing}: no such file\n"
    assert play.main(["aivai", "--pretrained", "battle", "--teammates", "bot:easy"]) == 2
    assert capsys.readouterr().err.startswith("error: --teammates: only pvai")
