"""The play tool: key -> action mapping, keyboard players, headless runs with --record, the window loop."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np
import pytest

from tank import battle_v0
from tank.controllers import BotController, IdleController, PolicyController, describe, random_policy
from tank.game import DOWN, LEFT, RIGHT, UP, action_direction
from tank.keyboard import PLAYER_ONE, PLAYER_TWO, SOLO, HumanPlayer, keys_to_action, pygame
from tank.episode import run_episode
from tank.lineup import build_controllers
from tank.play import main
from tank.window import PlayWindow, key_legend
from tank.recording import load_episode


def _direction(action: np.ndarray) -> int | None:
    return action_direction(float(action[0]), float(action[1]))


# ---------------------------------------------------------------------- keys -> action
@pytest.mark.parametrize(
    ("keys", "expected"),
    [
        (set(), [0.0, 0.0, -1.0]),
        ({pygame.K_w}, [0.0, 1.0, -1.0]),
        ({pygame.K_s}, [0.0, -1.0, -1.0]),
        ({pygame.K_a}, [-1.0, 0.0, -1.0]),
        ({pygame.K_d}, [1.0, 0.0, -1.0]),
        ({pygame.K_SPACE}, [0.0, 0.0, 1.0]),
        ({pygame.K_d, pygame.K_SPACE}, [1.0, 0.0, 1.0]),
        ({pygame.K_UP, pygame.K_RETURN}, [0.0, 0.0, -1.0]),  # player 2's keys do nothing for player 1
    ],
)
def test_player_one_keys(keys, expected):
    action = keys_to_action(keys, PLAYER_ONE)
    assert action.dtype == np.float32 and action.shape == (3,)
    np.testing.assert_array_equal(action, expected)


def test_keys_mean_the_env_directions():
    """The env reads move_y > 0 as up: each key must steer the way its label says."""
    for scheme in (PLAYER_ONE, PLAYER_TWO, SOLO):
        for keys, direction in ((scheme.up, UP), (scheme.down, DOWN), (scheme.left, LEFT), (scheme.right, RIGHT)):
            for key in keys:
                assert _direction(keys_to_action({key}, scheme)) == direction, (scheme.name, key)
        assert _direction(keys_to_action(set(), scheme)) is None


def test_player_two_and_solo_keys():
    np.testing.assert_array_equal(keys_to_action({pygame.K_LEFT, pygame.K_RETURN}, PLAYER_TWO), [-1.0, 0.0, 1.0])
    np.testing.assert_array_equal(keys_to_action({pygame.K_KP_ENTER}, PLAYER_TWO), [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(keys_to_action({pygame.K_w}, PLAYER_TWO), [0.0, 0.0, -1.0])
    np.testing.assert_array_equal(keys_to_action({pygame.K_DOWN}, SOLO), [0.0, -1.0, -1.0])
    np.testing.assert_array_equal(keys_to_action({pygame.K_a, pygame.K_SPACE}, SOLO), [-1.0, 0.0, 1.0])


def test_last_pressed_direction_wins_and_one_axis_only():
    held = {pygame.K_w, pygame.K_d}
    np.testing.assert_array_equal(keys_to_action(held, PLAYER_ONE, last_direction="right"), [1.0, 0.0, -1.0])
    np.testing.assert_array_equal(keys_to_action(held, PLAYER_ONE, last_direction="up"), [0.0, 1.0, -1.0])
    # the last pressed key was released: fixed priority up, down, left, right
    np.testing.assert_array_equal(keys_to_action(held, PLAYER_ONE, last_direction="left"), [0.0, 1.0, -1.0])
    np.testing.assert_array_equal(keys_to_action({pygame.K_a, pygame.K_d}, PLAYER_ONE), [-1.0, 0.0, -1.0])


# ---------------------------------------------------------------------- keyboard players
def _env(**kwargs):
    return battle_v0.parallel_env(controlled_teams=("red", "blue"), **kwargs)


def test_human_player_switches_tanks_and_keeps_taps():
    env = _env()
    env.reset(seed=0)
    game = env.game
    red = [a for a in env.possible_agents if a.startswith("red_")]
    human = HumanPlayer(PLAYER_ONE, 0, red, IdleController())
    assert human.selected == "red_0"
    human.key_down(pygame.K_TAB, game)
    assert human.selected == "red_1"
    game.tanks[2].alive = False  # red_2 destroyed: switching skips it
    human.key_down(pygame.K_TAB, game)
    assert human.selected == "red_0"
    # a tap (down and up before the step) still fires this step, and only this step
    human.new_frame(game)
    human.key_down(pygame.K_SPACE, game)
    human.key_up(pygame.K_SPACE)
    assert human.act("red_0", None, game)[2] == 1.0
    assert human.act("red_1", None, game).tolist() == [0.0, 0.0, -1.0]  # teammate: idle
    human.new_frame(game)
    assert human.act("red_0", None, game)[2] == -1.0
    game.tanks[0].alive = False  # the selected tank is destroyed: the next frame selects a live one
    human.new_frame(game)
    assert human.selected == "red_1"


def test_human_player_ignores_other_schemes_keys():
    env = _env()
    env.reset(seed=0)
    human = HumanPlayer(PLAYER_ONE, 0, ["red_0", "red_1", "red_2"], IdleController())
    human.key_down(pygame.K_RSHIFT, env.game)  # player 2's switch key
    human.key_down(pygame.K_UP, env.game)
    assert human.selected == "red_0" and human.held == set()


@pytest.mark.parametrize(
    ("lineup", "schemes", "bot_teams"),
    [
        ({"mode": "pvp"}, {"red": PLAYER_ONE, "blue": PLAYER_TWO}, set()),
        ({"mode": "pvb"}, {"red": SOLO}, {"blue"}),
        ({"mode": "pvb", "human_team": "blue"}, {"blue": SOLO}, {"red"}),
        ({"mode": "bvb"}, {}, {"red", "blue"}),
    ],
)
def test_modes_assign_keyboards_and_bots(lineup, schemes, bot_teams):
    env = _env()
    controllers, humans = build_controllers(env, **lineup)
    assert sorted(controllers) == sorted(env.possible_agents)
    assert {("red", "blue")[h.team]: h.scheme for h in humans} == schemes
    for agent, controller in controllers.items():
        team = agent.split("_")[0]
        assert isinstance(controller, HumanPlayer if team in schemes else BotController), agent
    assert {a.split("_")[0] for a, c in controllers.items() if isinstance(c, BotController)} == bot_teams
    legend = " ".join(line if isinstance(line, str) else line[0] for line in key_legend(humans))
    assert "ESC" in legend and "pause" in legend
    for scheme in schemes.values():
        assert scheme.move_label in legend and scheme.shoot_label in legend


# ---------------------------------------------------------------------- headless runs and records
def test_headless_bot_vs_bot_with_record(tmp_path, capsys):
    path = tmp_path / "episode.npz"
    assert main(["--mode", "bvb", "--headless", "--seed", "5", "--max-steps", "30", "--record", str(path)]) == 0
    assert "recorded" in capsys.readouterr().out
    episode = load_episode(path)
    env = _env()
    n, t = len(env.possible_agents), episode.num_steps
    obs_shape = env.observation_space(env.possible_agents[0]).shape
    assert episode.agents == env.possible_agents
    assert episode.teams == [a.split("_")[0] for a in env.possible_agents]
    assert 1 <= t <= 30 and episode.metadata["steps"] == t
    assert episode.observations.shape == (t + 1, n, *obs_shape) and episode.observations.dtype == np.float32
    assert episode.actions.shape == (t, n, 3) and episode.rewards.shape == (t, n)
    assert episode.alive.shape == episode.observed.shape == (t + 1, n)
    ended = episode.terminations | episode.truncations
    assert ended[-1][episode.alive[-2]].all(), "the last step ends every live agent"
    assert np.isfinite(episode.actions[episode.alive[:-1]]).all()
    assert np.isnan(episode.actions[~episode.alive[:-1]]).all()
    meta = episode.metadata
    assert (meta["task"], meta["seed"], meta["mode"]) == ("battle", 5, "bvb")
    assert meta["scenario"].endswith("battle.xlsx")
    assert set(meta["controllers"].values()) == {"bot:easy"}


def test_record_replays_to_the_same_trajectory():
    """Feeding the recorded actions to a fresh env with the recorded seed reproduces the record."""
    env = _env(max_cycles=25)
    controllers = {a: BotController("hard", seed=1) for a in env.possible_agents}
    result = run_episode(env, controllers, seed=11, record=True)
    episode = result.episode
    assert result.returns == pytest.approx(episode.returns())
    replay = _env(max_cycles=25)
    observations, _ = replay.reset(seed=11)
    for t in range(episode.num_steps):
        actions = {a: episode.actions[t, i] for i, a in enumerate(episode.agents) if episode.alive[t, i]}
        assert sorted(actions) == sorted(replay.agents)
        observations, rewards, terminations, truncations, _ = replay.step(actions)
        for agent, obs in observations.items():
            i = episode.agent_index(agent)
            np.testing.assert_array_equal(obs, episode.observations[t + 1, i])
            assert rewards[agent] == pytest.approx(episode.rewards[t, i])
            assert terminations[agent] == episode.terminations[t, i] and truncations[agent] == episode.truncations[t, i]
    assert not replay.agents


def test_policy_hook_drives_a_team(tmp_path):
    path = tmp_path / "policy.npz"
    argv = ["--mode", "bvb", "--headless", "--seed", "2", "--max-steps", "10", "--record", str(path),
            "--red-policy", "tank.controllers:random_policy", "--record-state"]
    assert main(argv) == 0
    episode = load_episode(path)
    red = [i for i, team in enumerate(episode.teams) if team == "red"]
    drivers = {episode.metadata["controllers"][episode.agents[i]] for i in red}
    assert drivers == {"policy:tank.controllers:random_policy"}
    first = episode.actions[0, red]
    assert np.all(np.abs(first) < 1.0) and len(np.unique(first)) > 3, "random continuous actions, not bot sticks"
    assert episode.states is not None and episode.states.shape[0] == episode.num_steps + 1


def _fire_ahead(agent, observation_space, action_space):
    """A policy factory given in code: every tank stands and fires."""
    return lambda observation: np.array([0.0, 0.0, 1.0], np.float32)


def test_policy_factories_from_code_drive_a_team(tmp_path, capsys):
    path = tmp_path / "coded.npz"
    argv = ["--mode", "bvb", "--headless", "--seed", "1", "--max-steps", "6", "--record", str(path)]
    assert main(argv, policy_factories={"blue": _fire_ahead}) == 0
    episode = load_episode(path)
    blue = [i for i, team in enumerate(episode.teams) if team == "blue"]
    assert {episode.metadata["controllers"][episode.agents[i]] for i in blue} == {
        f"policy:{__name__}:_fire_ahead"}
    np.testing.assert_array_equal(episode.actions[:, blue], np.tile([0.0, 0.0, 1.0], (6, len(blue), 1)))
    red = [i for i, team in enumerate(episode.teams) if team == "red"]
    assert not np.array_equal(episode.actions[:, red], np.tile([0.0, 0.0, 1.0], (6, len(red), 1)))  # red: the bot
    assert "episode 6 steps: a draw" in capsys.readouterr().out
    assert episode.metadata["reason"] == "time_up" and episode.metadata["winner"] == "draw"


@pytest.mark.parametrize(
    ("argv", "factories", "message"),
    [
        (["--mode", "pvb"], {"red": _fire_ahead}, "policy_factories['red']: the red team is played from the keyboard"),
        (["--mode", "bvb", "--headless", "--red-policy", "tank.controllers:random_policy"], {"red": _fire_ahead},
         "--red-policy: the red team already has a policy factory given in code"),
        (["--mode", "bvb", "--headless"], {"green": _fire_ahead}, "policy_factories: unknown team 'green'"),
        (["--mode", "bvb", "--headless", "--task", "scoring"], {"blue": _fire_ahead},
         "policy_factories['blue']: this scenario has no blue tanks"),
    ],
)
def test_bad_policy_factories_are_named(argv, factories, message, capsys):
    with pytest.raises(SystemExit):
        main(argv, policy_factories=factories)
    assert message in capsys.readouterr().err


def test_policy_factory_lets_a_player_take_the_other_team():
    env = _env()
    controllers, humans = build_controllers(env, mode="pvb", human_team="blue", policies={"red": (_fire_ahead, "f")})
    assert [("red", "blue")[h.team] for h in humans] == ["blue"]
    assert {describe(c) for a, c in controllers.items() if a.startswith("red_")} == {"policy:f"}


def test_policy_controller_checks_the_action():
    controller = PolicyController(lambda obs: np.zeros(2), name="broken")
    with pytest.raises(ValueError, match=r"broken for 'red_0' returned a bad action: .*got \(2,\)"):
        controller.act("red_0", np.zeros(4), None)
    policy = random_policy("red_0", None, None)
    assert policy(np.zeros(4)).shape == (3,)


def test_run_episode_needs_a_controller_per_agent():
    env = _env(max_cycles=5)
    with pytest.raises(ValueError, match="no controller for agents"):
        run_episode(env, {"red_0": IdleController()})


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--mode", "pvb", "--headless"], "--headless needs --mode bvb"),
        (["--mode", "pvp", "--task", "scoring", "--headless"], "--headless needs"),
        (["--mode", "pvp", "--task", "scoring"], "needs tanks on both teams"),
        (["--mode", "bvb", "--headless", "--red-policy", "nodots"], "expected 'package.module:function'"),
        (["--mode", "bvb", "--headless", "--red-policy", "tank.nothing_here:f"], "cannot import module"),
        (["--mode", "pvb", "--red-policy", "tank.controllers:random_policy"], "played from the keyboard"),
        (["--mode", "bvb", "--headless", "--max-steps", "0"], "--max-steps must be >= 1"),
        (["--mode", "bvb", "--headless", "--scenario", "missing.xlsx"], "missing.xlsx"),
    ],
)
def test_bad_arguments_are_named(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


# ---------------------------------------------------------------------- the window loop
def _pressing_window(keys_each_frame):
    """A PlayWindow class whose every drawn frame is followed by the given key presses (real pygame events)."""

    class PressingWindow(PlayWindow):
        def draw(self, game, message=None, fps=None):
            super().draw(game, message, fps)
            for key in keys_each_frame:
                pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=key, mod=0, unicode="", scancode=0))

    return PressingWindow


def _window_with_keys(humans, keys_each_frame):
    return _pressing_window(keys_each_frame)(humans, key_legend(humans), fps=0, tile_size=16)


def test_window_episode_takes_keyboard_input():
    env = _env(max_cycles=6)
    env.reset(seed=0)
    red = [a for a in env.possible_agents if a.startswith("red_")]
    human = HumanPlayer(PLAYER_ONE, 0, red, IdleController())
    window = _window_with_keys([human], [pygame.K_SPACE])
    controllers = {a: human for a in red} | {a: IdleController() for a in env.possible_agents if a not in red}
    result = run_episode(env, controllers, seed=0, window=window, record=True)
    window.close()
    assert result.completed and result.steps == 6
    episode = result.episode
    fired = episode.actions[:, episode.agent_index("red_0"), 2]
    np.testing.assert_array_equal(fired, np.ones(6))  # the player's tank shoots every step
    assert (episode.actions[:, episode.agent_index("red_1"), 2] == -1.0).all()


def test_escape_quits_and_the_record_says_so():
    env = _env(max_cycles=50)
    env.reset(seed=0)
    human = HumanPlayer(SOLO, 0, ["red_0", "red_1", "red_2"], IdleController())
    window = _window_with_keys([human], [pygame.K_ESCAPE])
    controllers = dict.fromkeys(env.possible_agents, human)
    result = run_episode(env, controllers, seed=0, window=window, record=True)
    window.close()
    assert not result.completed and result.steps == 0
    assert result.episode.metadata["completed"] is False and result.episode.num_steps == 0


def test_main_opens_a_window_for_two_players(monkeypatch, tmp_path, capsys):
    import tank.play

    monkeypatch.setattr(tank.play, "PlayWindow", _pressing_window([pygame.K_SPACE, pygame.K_RETURN]))
    path = tmp_path / "pvp.npz"
    argv = ["--mode", "pvp", "--max-steps", "4", "--fps", "0", "--seed", "1", "--rounds", "1", "--record", str(path)]
    assert main(argv) == 0
    episode = load_episode(path)
    controllers = episode.metadata["controllers"]
    assert controllers["red_0"] == "keyboard:player 1" and controllers["blue_0"] == "keyboard:player 2"
    # each player's selected tank fires at the first step (SPACE for player 1, ENTER for player 2)
    assert episode.actions[0, episode.agent_index("red_0"), 2] == 1.0
    assert episode.actions[0, episode.agent_index("blue_0"), 2] == 1.0


def test_without_a_screen_the_tool_says_so(monkeypatch, capsys):
    import tank.window

    # as if SDL had fallen back to an invisible driver on its own
    monkeypatch.setattr(tank.window, "_driver_chosen_by_user", lambda: False)
    assert main(["--mode", "bvb", "--max-steps", "3", "--fps", "0"]) == 1
    assert "cannot open a window" in capsys.readouterr().err
