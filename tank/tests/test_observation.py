"""Every observation and state equals one rebuilt from the game's units by the layout's description.

The builder in tank.observation is written for speed (one python list, one write, one gather); the
reference here is written for reading: slot by slot from ``game.tanks``, ``game.bases`` and
``game.points``, with numpy float32 arithmetic, as the module docstring describes an observation.
"""

from __future__ import annotations

import numpy as np
import pytest

from tank import battle_v0, scoring_v0
from tank.env import shipped_scenario
from tank.observation import SLOT_WIDTH
from tank.rules import STALL_STEPS
from tank.scenario import EMPTY
from tank.views import IMAGE_CHANNELS, WINDOW

F32 = np.float32


def unit_slot(alive, hp, row, col, own, facing=None, cooldown=0.0) -> np.ndarray:
    """One unit slot (FEATURE_NAMES) seen from ``own`` = (row, col) as float32 fractions of the map."""
    if not alive:
        return np.zeros(SLOT_WIDTH, F32)
    slot = np.zeros(SLOT_WIDTH, F32)
    slot[:4] = (1.0, hp, row, col)
    slot[4:6] = slot[2:4] - np.asarray(own, F32)  # float32 subtraction
    if facing is not None:
        slot[6 + facing] = 1.0
    slot[10] = cooldown
    return slot


def position(game, row, col) -> np.ndarray:
    return np.array((row / max(game.height - 1, 1), col / max(game.width - 1, 1)), F32)


def tank_slot(game, tank, own) -> np.ndarray:
    return unit_slot(tank.alive, tank.hp / tank.max_hp, *position(game, tank.row, tank.col), own, tank.facing,
                     tank.cooldown / tank.unit.fire_cooldown)


STEPS = ((-1, 0), (0, 1), (1, 0), (0, -1))  # up, right, down, left: the status slot's order


def blocked_sides(game, tank) -> list[float]:
    """1 where the map edge, a wall or a live base is next to ``tank`` (up, right, down, left)."""
    terrain = game.terrain
    live_bases = {(base.row, base.col) for base in game.bases if base.alive}
    sides = []
    for dr, dc in STEPS:
        r, c = tank.row + dr, tank.col + dc
        on_map = 0 <= r < game.height and 0 <= c < game.width
        sides.append(float(not on_map or terrain[r, c] != EMPTY or (r, c) in live_bases))
    return sides


def enemy_lines(game, tank) -> list[float]:
    """1 in each direction in which, walking from ``tank`` over empty terrain until a wall or the map edge,
    a live enemy tank or the live enemy base stands (tanks and bullets do not stop the walk)."""
    terrain = game.terrain
    enemies = {(t.row, t.col) for t in game.tanks if t.alive and t.team != tank.team}
    enemies |= {(b.row, b.col) for b in game.bases if b.alive and b.team != tank.team}
    bits = []
    for dr, dc in STEPS:
        r, c, seen = tank.row + dr, tank.col + dc, False
        while 0 <= r < game.height and 0 <= c < game.width and terrain[r, c] == EMPTY:
            seen = seen or (r, c) in enemies
            r, c = r + dr, c + dc
        bits.append(float(seen))
    return bits


def expected_observation(env, index) -> np.ndarray:
    """Tank ``index``'s observation rebuilt slot by slot."""
    game, layout, rules = env.game, env.observation_layout, env.scenario.rules
    me = game.tanks[index]
    own = position(game, me.row, me.col)  # a destroyed tank: where it died
    team_tanks = [t for t in game.tanks if t.team == me.team]
    enemy_tanks = [t for t in game.tanks if t.team != me.team]
    bases = {base.team: base for base in game.bases}
    zero = np.zeros(SLOT_WIDTH, F32)
    slots = []
    for kind, count in layout.slots:
        if kind in ("friendly_base", "enemy_base"):
            base = bases.get(me.team if kind == "friendly_base" else 1 - me.team)
            slots.append(zero if base is None else unit_slot(
                base.alive, base.hp / base.max_hp, *position(game, base.row, base.col), own))
        elif kind in ("friendly_tanks", "enemy_tanks"):
            tanks = [me] + [t for t in team_tanks if t is not me] if kind == "friendly_tanks" else enemy_tanks
            slots += [tank_slot(game, t, own) for t in tanks] + [zero] * (count - len(tanks))
        elif kind == "points":
            # nearest first; the sort is stable, so ties keep the order of game.points
            nearest = sorted(game.points, key=lambda p: game.point_distance(p, me.row, me.col))
            slots += [unit_slot(True, 0.0, *position(game, r, c), own) for r, c in nearest]
        elif kind == "status":
            status = np.zeros(SLOT_WIDTH, F32)
            status[:4] = blocked_sides(game, me)
            status[4] = (game.max_steps - game.step_count) / game.max_steps
            if rules.observe_stall:
                status[5] = (game.step_count - me.moved_at) / STALL_STEPS
            if rules.observe_lines:
                status[6:10] = enemy_lines(game, me)
            slots.append(status)
    features = np.concatenate(slots)
    image = game.views[me.team, :, me.row : me.row + WINDOW, me.col : me.col + WINDOW]
    return np.concatenate((features, image.ravel()))


def expected_state(env) -> np.ndarray:
    """The global state rebuilt: absolute features of every tank, then both bases, then the points
    (each unit seen from its own tile, so its relative columns are 0: the state has none)."""
    game = env.game
    rows = [tank_slot(game, t, position(game, t.row, t.col)) for t in game.tanks]
    bases = {base.team: base for base in game.bases}
    for team in (0, 1):
        base = bases.get(team)
        where = None if base is None else position(game, base.row, base.col)
        rows.append(np.zeros(SLOT_WIDTH, F32) if base is None else unit_slot(
            base.alive, base.hp / base.max_hp, *where, where))
    for r, c in game.points:
        where = position(game, r, c)
        rows.append(unit_slot(True, 0.0, *where, where))
    p = game.pad
    return np.concatenate([*rows, game.layers[:, p:-p, p:-p].ravel()])


CASES = [  # workbook, env module, env arguments, whether random play there destroys tanks
    ("scoring.xlsx", scoring_v0, {}, False),
    ("scoring_paper.xlsx", scoring_v0, {}, False),
    ("maze_scoring.xlsx", scoring_v0, {}, False),
    ("battle.xlsx", battle_v0, {"bot_difficulty": "hard"}, True),
    ("battle.xlsx", battle_v0, {"controlled_teams": ("red", "blue")}, True),
    ("battle_paper.xlsx", battle_v0, {"controlled_teams": ("blue",)}, True),
    ("duel.xlsx", battle_v0, {"controlled_teams": ("red", "blue")}, False),
    ("skirmish.xlsx", battle_v0, {}, False),
]


@pytest.mark.parametrize("workbook, module, kwargs, destroys", CASES, ids=[f"{c[0]}-{i}" for i, c in enumerate(CASES)])
def test_every_observation_and_state_is_the_one_rebuilt_from_the_units(workbook, module, kwargs, destroys):
    env = module.parallel_env(scenario=shipped_scenario(workbook), **kwargs)
    raw = env.unwrapped
    assert len(IMAGE_CHANNELS) * WINDOW * WINDOW + raw.observation_layout.n_features == raw.observation_layout.size
    rng = np.random.default_rng(0)
    checked, deaths = 0, 0
    for episode in range(4):
        observations, _ = env.reset(seed=episode)
        for _ in range(250):
            for agent, observation in observations.items():
                expected = expected_observation(raw, raw._index[agent])
                assert np.array_equal(observation, expected), f"{workbook} {agent} at step {raw.game.step_count}"
                checked += 1
            state = env.state()
            assert state.shape == env.state_space.shape and np.array_equal(state, expected_state(raw))
            if not env.agents:
                break
            actions = {agent: rng.uniform(-1, 1, 3).astype(np.float32) for agent in env.agents}
            observations, _, terminations, _, _ = env.step(actions)
            deaths += sum(terminations.values())
    assert checked > 200
    if destroys:
        assert deaths, "no tank died: the destroyed-unit slots went unchecked"
