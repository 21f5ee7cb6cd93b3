"""The renderer on the real env: frame shape, HUD, team colours, walls, units, headless drawing."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np
import pytest

from tank import battle_v0, scoring_v0
from tank.game import action_direction
from tank.rendering import (
    BRICK,
    HP_FILL,
    HUD_BACKGROUND,
    POINT,
    SELECTED,
    STONE,
    TEAM_COLOURS,
    TERRAIN_BRICK,
    TERRAIN_STONE,
    Renderer,
)

TILE = 24
STAY = np.array([0.0, 0.0, -1.0], dtype=np.float32)


def _battle(**kwargs):
    env = battle_v0.parallel_env(controlled_teams=("red", "blue"), render_mode="rgb_array", **kwargs)
    env.reset(seed=0)
    return env


def _tile(frame: np.ndarray, game, row: int, col: int, tile: int = TILE) -> np.ndarray:
    """The pixels of one map tile (the map starts below the HUD strip)."""
    hud = frame.shape[0] - game.height * tile
    return frame[hud + row * tile : hud + (row + 1) * tile, col * tile : (col + 1) * tile]


def _has_colour(pixels: np.ndarray, colour) -> bool:
    return bool((pixels.reshape(-1, 3) == np.array(colour, dtype=np.uint8)).all(axis=1).any())


def _count_colour(pixels: np.ndarray, colour) -> int:
    return int((pixels.reshape(-1, 3) == np.array(colour, dtype=np.uint8)).all(axis=1).sum())


def test_rgb_array_shape_dtype_and_hud_strip():
    env = _battle()
    frame = env.render()
    game = env.game
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[1] == game.width * TILE
    hud = frame.shape[0] - game.height * TILE
    assert hud >= 16, "a HUD strip above the map"
    strip = frame[:hud]
    assert _count_colour(strip, HUD_BACKGROUND) > strip.shape[0] * strip.shape[1] // 2
    assert len(np.unique(strip.reshape(-1, 3), axis=0)) > 3, "HUD has (anti-aliased) text"
    env.close()


def test_hud_changes_with_the_step_count_only_in_the_strip():
    env = _battle()
    before = env.render()
    env.step({agent: STAY for agent in env.agents})
    after = env.render()
    hud = before.shape[0] - env.game.height * TILE
    assert not np.array_equal(before[:hud], after[:hud]), "step count is shown"
    np.testing.assert_array_equal(before[hud:], after[hud:])  # nobody moved or fired


def test_frame_changes_where_a_tank_moves():
    env = _battle()
    game = env.game
    tank = game.tanks[0]
    mask = game.move_mask(0)
    direction = int(np.flatnonzero(mask)[0])
    move = {0: (0.0, 1.0), 1: (1.0, 0.0), 2: (0.0, -1.0), 3: (-1.0, 0.0)}[direction]
    assert action_direction(*move) == direction
    old = (tank.row, tank.col)
    before = env.render()
    actions = {agent: STAY for agent in env.agents}
    actions[tank.agent] = np.array([*move, -1.0], dtype=np.float32)
    env.step(actions)
    assert (tank.row, tank.col) != old
    after = env.render()
    assert not np.array_equal(_tile(before, game, *old), _tile(after, game, *old))
    assert not np.array_equal(_tile(before, game, tank.row, tank.col), _tile(after, game, tank.row, tank.col))
    assert _has_colour(_tile(after, game, tank.row, tank.col), TEAM_COLOURS[0])
    assert not _has_colour(_tile(after, game, *old), TEAM_COLOURS[0])


def test_team_colours_appear_on_their_tanks():
    env = _battle()
    frame = env.render()
    for tank in env.game.tanks:
        pixels = _tile(frame, env.game, tank.row, tank.col)
        assert _has_colour(pixels, TEAM_COLOURS[tank.team]), tank.agent
        assert not _has_colour(pixels, TEAM_COLOURS[1 - tank.team]), tank.agent
    scoring = scoring_v0.parallel_env(render_mode="rgb_array")
    scoring.reset(seed=0)
    assert not _has_colour(scoring.render(), TEAM_COLOURS[1]), "scoring has no blue team"


def test_brick_and_stone_look_different():
    env = _battle()
    frame, game = env.render(), env.game
    terrain = np.asarray(game.terrain)
    brick = tuple(np.argwhere(terrain == TERRAIN_BRICK)[0])
    stone = tuple(np.argwhere(terrain == TERRAIN_STONE)[0])
    brick_pixels, stone_pixels = _tile(frame, game, *brick), _tile(frame, game, *stone)
    assert _count_colour(brick_pixels, BRICK) > TILE * TILE // 3 and not _has_colour(brick_pixels, STONE)
    assert _count_colour(stone_pixels, STONE) > TILE * TILE // 3 and not _has_colour(stone_pixels, BRICK)


def test_scoring_points_are_drawn():
    env = scoring_v0.parallel_env(render_mode="rgb_array")
    env.reset(seed=1)
    frame = env.render()
    assert env.game.points
    for row, col in env.game.points:
        assert _has_colour(_tile(frame, env.game, row, col), POINT)


def test_hp_bar_shrinks_with_hp():
    env = _battle()
    game = env.game
    renderer = Renderer(TILE)
    tank = game.tanks[0]
    full = _count_colour(_tile(renderer.draw(game), game, tank.row, tank.col), HP_FILL)
    tank.hp = tank.max_hp / 3  # the renderer only reads the game
    third = _count_colour(_tile(renderer.draw(game), game, tank.row, tank.col), HP_FILL)
    assert full > 0 and third == pytest.approx(full / 3, abs=max(2, full // 10))
    for base in game.bases:
        assert _has_colour(_tile(renderer.draw(game), game, base.row, base.col), HP_FILL)


def test_bullets_are_drawn():
    env = _battle()
    game = env.game
    renderer = Renderer(TILE)
    before = renderer.draw(game)
    env.step({agent: np.array([0.0, 0.0, 1.0], dtype=np.float32) for agent in env.agents})
    assert game.bullets, "every tank fired"
    after = renderer.draw(game)
    for bullet in game.bullets:
        centre = _tile(after, game, bullet.row, bullet.col)[TILE // 2, TILE // 2]
        assert tuple(centre) == (255, 255, 255), "a bullet's white core at the tile centre"
        here = (bullet.row, bullet.col)
        assert not np.array_equal(_tile(before, game, *here), _tile(after, game, *here))


def test_selected_tank_is_outlined_and_message_drawn():
    env = _battle()
    renderer = Renderer(TILE)
    plain = renderer.draw(env.game)
    assert not _has_colour(plain, SELECTED)
    tank = env.game.tanks[1]
    outlined = renderer.draw(env.game, selected={tank.agent})
    assert _has_colour(_tile(outlined, env.game, tank.row, tank.col), SELECTED)
    assert not np.array_equal(renderer.draw(env.game, message="PAUSED"), plain)


def test_a_message_of_several_lines_and_the_hud_status():
    env = _battle()
    renderer = Renderer(TILE)
    plain = renderer.draw(env.game)

    def rows_changed(frame):
        return int(np.any(frame != plain, axis=(1, 2)).sum())

    one = renderer.draw(env.game, message="RED WINS")
    lines = ["RED WINS", "RED destroyed the BLUE base", "RED 1 - 0 BLUE, round 2 of 3 next", "", "ENTER  next round"]
    several = renderer.draw(env.game, message=lines)
    assert rows_changed(several) > rows_changed(one) > 0, "the band grows with its lines"
    with_status = renderer.draw(env.game, status="RED 1 - 0 BLUE, round 2 of 3")
    map_rows = env.game.height * TILE
    np.testing.assert_array_equal(with_status[-map_rows:], plain[-map_rows:])  # only the HUD changes
    assert _has_colour(with_status[:-map_rows], SELECTED), "the status is drawn in the HUD"
    assert not _has_colour(plain[:-map_rows], SELECTED)


def test_legend_panel_widens_the_frame():
    env = _battle()
    plain = Renderer(TILE).draw(env.game)
    with_legend = Renderer(TILE, legend=["W A S D  move", ("SPACE  shoot", (255, 0, 0))]).draw(env.game)
    assert with_legend.shape[1] > plain.shape[1]
    map_rows = env.game.height * TILE
    np.testing.assert_array_equal(with_legend[-map_rows:, : plain.shape[1]], plain[-map_rows:])


def test_draw_opens_no_window_and_human_mode_shows_one():
    import pygame

    env = _battle()
    env.render()
    assert not pygame.display.get_init() or pygame.display.get_surface() is None
    human = battle_v0.parallel_env(render_mode="human")
    human.reset(seed=0)  # reset renders in human mode
    assert pygame.display.get_surface() is not None
    human.close()
    assert not pygame.display.get_init()


def test_tile_size_is_checked():
    with pytest.raises(ValueError, match="tile_size"):
        Renderer(tile_size=2)
