"""Invariants under long random play, rewards recomputed from the rules sheet, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tank import battle_v0, scoring_v0
from tank.bots import ScriptedBot
from tank.env import TankEnv, shipped_scenario
from tank.game import COL_STEP, ROW_STEP, Game
from tank.rules import DEFAULT_UNITS, Rules, UnitType
from tank.scenario import BRICK, EMPTY, STONE, Scenario
from tank.workbook import load_scenario


class InvariantChecker:
    """Compares each game state with the previous one and fails on any broken invariant."""

    def __init__(self, game: Game):
        self.game = game
        self._snapshot()

    def _snapshot(self):
        g = self.game
        self.terrain = g.terrain.copy()
        self.tanks = [(t.row, t.col, t.hp, t.alive) for t in g.tanks]
        self.bullets = [(b, b.row, b.col) for b in g.bullets]  # objects, not ids: ids are reused

    def check(self):
        g = self.game
        terrain = g.terrain
        # bricks only disappear, stone never changes, nothing else appears
        assert np.array_equal(terrain == STONE, self.terrain == STONE)
        assert not ((terrain == BRICK) & (self.terrain != BRICK)).any()
        live = [t for t in g.tanks if t.alive]
        cells = [(t.row, t.col) for t in live]
        assert len(cells) == len(set(cells)), f"two tanks on one tile: {live}"
        for t, (row, col, hp, alive) in zip(g.tanks, self.tanks):
            assert 0 <= t.hp <= t.max_hp, t
            assert 0 <= t.row < g.height and 0 <= t.col < g.width, t
            assert t.alive == (t.hp > 0), t
            if t.alive and not alive:  # the dead stay dead, or return whole to their spawn (rule respawn_delay)
                assert g.rules.respawn_delay and (t.row, t.col) == t.spawn and t.hp == t.max_hp, t
            else:
                assert t.hp <= hp, t
            if t.alive and alive:
                assert abs(t.row - row) + abs(t.col - col) <= 1, t  # at most one tile per step
                assert self.terrain[t.row, t.col] == EMPTY and terrain[t.row, t.col] == EMPTY, t
                assert g.tank_at[t.row][t.col] == t.index
        for base in g.bases:
            assert 0 <= base.hp <= base.max_hp and base.alive == (base.hp > 0)
        for b in g.bullets:
            assert 0 <= b.row < g.height and 0 <= b.col < g.width, b
            start = next(((r, c) for old, r, c in self.bullets if old is b), None)
            if start is not None:  # None: fired this step
                self._check_path(start, b)
        assert sum(i >= 0 for row in g.tank_at for i in row) == len(live)
        self._check_move_masks(live)
        # the observation layers of walls follow the terrain, in both teams' views
        p = g.pad
        for view in g.views:
            assert np.array_equal(view[0, p:-p, p:-p] == 1, terrain == STONE)
            assert np.array_equal(view[1, p:-p, p:-p] == 1, terrain == BRICK)
        # and the unit layers follow the live tanks and bases (friendly first in each team's view)
        for team in (0, 1):
            units = np.zeros((g.height, g.width), dtype=bool)
            for unit in live + [base for base in g.bases if base.alive]:
                if unit.team == team:
                    units[unit.row, unit.col] = True
            assert np.array_equal(g.views[0][2 + team, p:-p, p:-p] == 1, units)
            assert np.array_equal(g.views[1][3 - team, p:-p, p:-p] == 1, units)
        self._snapshot()

    def _check_move_masks(self, live):
        """The move masks (kept up to date as bricks and bases fall) equal the ones recomputed
        from the map: 0 toward the edge, a wall or a live base."""
        g = self.game
        bases = {(base.row, base.col) for base in g.bases if base.alive}
        for t, mask in zip(live, g.move_masks([t.index for t in live])):
            expected = []
            for row, col in ((t.row + dr, t.col + dc) for dr, dc in zip(ROW_STEP, COL_STEP)):
                inside = 0 <= row < g.height and 0 <= col < g.width
                expected.append(int(inside and g.terrain[row, col] == EMPTY and (row, col) not in bases))
            assert mask.tolist() == expected, t
            assert g.move_mask(t.index).tolist() == expected, t

    def _check_path(self, start, b):
        """A bullet that survived a step flew straight, crossed no stone and no standing brick
        (a brick shot away earlier in the same step may be crossed)."""
        r, c = start
        steps = abs(b.row - r) + abs(b.col - c)
        assert steps <= b.speed and (b.row - r, b.col - c) == (ROW_STEP[b.facing] * steps, COL_STEP[b.facing] * steps)
        for k in range(1, steps + 1):
            row, col = r + ROW_STEP[b.facing] * k, c + COL_STEP[b.facing] * k
            assert self.terrain[row, col] != STONE and self.game.terrain[row, col] == EMPTY, f"{b} passed a wall"


def expected_duel_rewards(rules: Rules, game: Game, before) -> list[float]:
    """Rewards of a one-tank-per-team game recomputed from HP changes and the rules."""
    (red_hp, blue_hp), base_hp = before
    red, blue = game.tanks
    rewards = []
    for me, my_hp, enemy, enemy_hp in ((red, red_hp, blue, blue_hp), (blue, blue_hp, red, red_hp)):
        reward = rules.reward_damage * (enemy_hp - enemy.hp) + rules.reward_damage_taken * (my_hp - me.hp)
        if enemy_hp > 0 and not enemy.alive:
            reward += rules.reward_kill
        if my_hp > 0 and not me.alive:
            reward += rules.reward_death
        for base in game.bases:
            if base.team != me.team:
                reward += rules.reward_base_damage * (base_hp[base.team] - base.hp)
                if base_hp[base.team] > 0 and not base.alive:
                    reward += rules.reward_base_destroyed
            elif my_hp > 0:  # in the game this step (no returns in the duel)
                reward += rules.reward_base_damage_taken * (base_hp[base.team] - base.hp)
        if me.alive and game.winner is not None:
            reward += {-1: rules.reward_draw, me.team: rules.reward_win}.get(game.winner, rules.reward_loss)
        rewards.append(reward)
    return rewards


def random_play(env: TankEnv, steps: int, seed: int, on_step=None):
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    checker = InvariantChecker(env.game)
    for _ in range(steps):
        if not env.agents:
            env.reset()
            checker = InvariantChecker(env.game)
        before = ([t.hp for t in env.game.tanks], {b.team: b.hp for b in env.game.bases})
        actions = {agent: rng.uniform(-1, 1, 3).astype(np.float32) for agent in env.agents}
        result = env.step(actions)
        checker.check()
        if on_step:
            on_step(env, before, result)


@pytest.mark.parametrize("difficulty", ["easy", "hard"])
def test_battle_invariants(difficulty):
    random_play(battle_v0.parallel_env(bot_difficulty=difficulty), steps=6000, seed=1)


def test_battle_invariants_with_friendly_fire_and_fast_bullets():
    scenario = load_scenario(shipped_scenario("battle.xlsx")).replace_rules(friendly_fire=True, bullets_collide=False)
    scenario = dataclasses.replace(
        scenario, units={k: dataclasses.replace(u, bullet_speed=3, fire_cooldown=1) for k, u in scenario.units.items()}
    )
    random_play(TankEnv(scenario, controlled_teams=("red", "blue")), steps=4000, seed=2)


@pytest.mark.parametrize("base_damage_taken", [0.0, -0.7])
def test_duel_rewards_match_the_rules_sheet(base_damage_taken):
    scenario = load_scenario(shipped_scenario("duel.xlsx")).replace_rules(reward_base_damage_taken=base_damage_taken)
    env = battle_v0.parallel_env(scenario=scenario, controlled_teams=("red", "blue"))
    rules = env.scenario.rules
    checked = {"steps": 0, "nonzero": 0}

    def on_step(env, before, result):
        _, rewards, _, _, _ = result
        expected = expected_duel_rewards(rules, env.game, before)
        for agent, value in zip(("red_0", "blue_0"), expected):
            if agent in rewards:
                assert rewards[agent] == pytest.approx(value), (agent, env.game.step_count)
                checked["nonzero"] += value != 0
        checked["steps"] += 1

    random_play(env, steps=6000, seed=3, on_step=on_step)
    assert checked["nonzero"] > 20  # the check saw real damage, kills and outcomes


def path_lengths(terrain: np.ndarray, start: tuple[int, int]) -> dict[tuple[int, int], int]:
    """Tiles reachable from ``start`` without crossing stone, with their path length (a plain BFS)."""
    lengths, queue = {start: 0}, [start]
    for r, c in queue:
        for nr, nc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            inside = 0 <= nr < terrain.shape[0] and 0 <= nc < terrain.shape[1]
            if inside and terrain[nr, nc] != STONE and (nr, nc) not in lengths:
                lengths[(nr, nc)] = lengths[(r, c)] + 1
                queue.append((nr, nc))
    return lengths


@pytest.mark.parametrize("workbook", ["scoring.xlsx", "scoring_paper.xlsx"])
def test_scoring_rewards_match_the_rules_sheet(workbook):
    env = scoring_v0.parallel_env(scenario=shipped_scenario(workbook))
    rules = env.scenario.rules
    assert rules.path_distance == (workbook == "scoring.xlsx")  # the shipped map's rule, the paper's Manhattan
    touched = []
    # the start map's stone never changes (bricks do, and count as passable): one BFS per candidate
    paths = {point: path_lengths(env.scenario.terrain, point) for point in env.scenario.point_candidates}

    def distance(tank, points):
        if rules.path_distance:
            return min(paths[point].get((tank.row, tank.col), env.game.height * env.game.width) for point in points)
        return min(abs(tank.row - r) + abs(tank.col - c) for r, c in points)

    state = {}

    def on_step(env, before, result):
        _, rewards, _, _, _ = result
        game = env.game
        old_points = state["points"]
        for tank in game.tanks:
            collected = (tank.row, tank.col) in old_points
            expected = rules.reward_point * collected
            expected += rules.reward_point_distance * (state["distance"][tank.index] - distance(tank, old_points))
            assert rewards[tank.agent] == pytest.approx(expected)
            touched.append(collected)
        assert len(set(game.points)) == rules.active_points
        remember(env)

    def remember(env):
        state["points"] = list(env.game.points)
        state["distance"] = [distance(t, env.game.points) for t in env.game.tanks]

    original_reset = env.reset

    def reset(*args, **kwargs):
        result = original_reset(*args, **kwargs)
        remember(env)
        return result

    env.reset = reset
    random_play(env, steps=5000, seed=4, on_step=on_step)
    assert sum(touched) > 5


def test_scores_sum_team_rewards():
    """game.scores (the HUD's numbers) is each team's cumulative reward."""
    game = Game(load_scenario(shipped_scenario("battle.xlsx")))
    game.reset(np.random.default_rng(5))
    bots = [ScriptedBot("hard", seed=1), ScriptedBot("easy", seed=2)]
    totals = np.zeros(2)
    while not (game.over or game.truncated):
        actions = np.stack([bots[t.team].act(game, t.index) for t in game.tanks])
        rewards = game.step(actions)
        for tank in game.tanks:
            totals[tank.team] += rewards[tank.index]
    assert game.scores == pytest.approx(totals.tolist()) and np.abs(totals).sum() > 0


@pytest.mark.parametrize("mod", [scoring_v0, battle_v0], ids=["scoring", "battle"])
def test_same_seed_same_actions_same_trajectory(mod):
    def trajectory():
        env = mod.parallel_env(bot_difficulty="hard")
        rng = np.random.default_rng(11)
        obs, _ = env.reset(seed=7)
        out = [obs]
        for _ in range(300):
            if not env.agents:
                break
            out.append(env.step({a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents}))
        return out, env.state()

    (a, state_a), (b, state_b) = trajectory(), trajectory()
    assert len(a) == len(b) and np.array_equal(state_a, state_b)
    for x, y in zip(a, b):
        assert repr(x) == repr(y)


# ---------------------------------------------------------------- property-based, random maps
_tiles = st.sampled_from([EMPTY] * 6 + [BRICK] * 2 + [STONE])


@st.composite
def scenarios(draw):
    height, width = draw(st.integers(5, 9)), draw(st.integers(5, 9))
    terrain = np.array(draw(st.lists(_tiles, min_size=height * width, max_size=height * width)), dtype=np.int8)
    terrain = terrain.reshape(height, width)
    free = [(r, c) for r in range(height) for c in range(width) if terrain[r, c] == EMPTY]
    cells = draw(st.permutations(free)) if len(free) >= 6 else None
    if cells is None:
        terrain[:] = EMPTY
        cells = [(r, c) for r in range(height) for c in range(width)]
    red, blue, bases = cells[:2], cells[2:4], cells[4:6]
    unit = UnitType(
        "tank", hp=draw(st.sampled_from([1.0, 2.0, 3.5])), move_interval=draw(st.integers(1, 2)),
        fire_cooldown=draw(st.integers(1, 4)), bullet_speed=draw(st.integers(1, 3)),
        bullet_damage=draw(st.sampled_from([0.5, 1.0, 2.0])),
    )
    kinds = {"tank": unit, "base": DEFAULT_UNITS["base"]}
    units = {f"{team}_{kind}": dataclasses.replace(kinds[kind], name=f"{team}_{kind}")
             for team in ("red", "blue") for kind in kinds}
    rules = Rules(
        max_steps=150, friendly_fire=draw(st.booleans()), bullets_collide=draw(st.booleans()),
        win_destroy_base=draw(st.booleans()), respawn_delay=draw(st.sampled_from([0, 0, 1, 3])),
    )
    return Scenario("random", terrain, (tuple(red), tuple(blue)), (bases[0], bases[1]), (), units, rules)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario=scenarios(), seed=st.integers(0, 2**16))
def test_invariants_on_random_maps(scenario, seed):
    env = TankEnv(scenario, controlled_teams=("red", "blue"))
    random_play(env, steps=300, seed=seed)
