"""Inputs a careless or hostile user gives, class by class (issue 21): each is refused with an
error that names the problem and the place, or accepted by the stated policy (docs/tank.md)."""

from __future__ import annotations

import dataclasses
import gc
import warnings

import numpy as np
import pytest

from tank import battle_v0, scoring_v0
from tank.bots import ScriptedBot
from tank.controllers import BotController
from tank.env import shipped_scenario
from tank.episode import run_episode
from tank.recording import EpisodeFormatError, load_episode, save_episode
from tank.rules import DEFAULT_UNITS, Rules, ScenarioError, UnitType
from tank.scenario import BRICK, STONE, Scenario
from tank.workbook import load_scenario, template_map, write_scenario


@pytest.fixture(scope="module")
def duel():
    return load_scenario(shipped_scenario("duel.xlsx"))


# ---------------------------------------------------------------- a Scenario made in code
def test_a_scenario_built_in_code_is_checked_like_a_workbook(duel):
    stone = next((r, c) for r in range(duel.height) for c in range(duel.width) if duel.terrain[r, c] == STONE)
    brick = next((r, c) for r in range(duel.height) for c in range(duel.width) if duel.terrain[r, c] == BRICK)
    cases = [
        ({"spawns": ((stone,), duel.spawns[1])}, r"spawns\[0\]\[0\] .* is on a stone tile"),
        ({"spawns": ((brick,), duel.spawns[1])}, r"spawns\[0\]\[0\] .* is on a brick tile"),
        ({"spawns": (((99, 1),), duel.spawns[1])}, r"spawns\[0\]\[0\] \(99, 1\) is off the 13x13 map"),
        ({"spawns": (duel.spawns[0], duel.spawns[0])}, r"spawns\[1\]\[0\] .* is the tile of spawns\[0\]\[0\]"),
        ({"spawns": ((), duel.spawns[1])}, "no red tank spawn"),
        ({"spawns": ((True, 1),)}, "one entry per team"),
        ({"spawns": (((True, 1),), duel.spawns[1])}, "pair of whole numbers"),
        ({"bases": (duel.spawns[0][0], None)}, r"bases\[0\] .* is the tile of spawns\[0\]\[0\]"),
        ({"spawns": (duel.spawns[0], ())}, "blue base but no blue tank spawn"),
        ({"terrain": np.full((3, 3), 0)}, "terrain: map is 3x3 tiles, the minimum is 5x5"),
        ({"terrain": np.full((13, 13), 7)}, r"terrain\[0, 0\] is 7"),
        ({"terrain": np.zeros((13, 13), dtype=float)}, "terrain must be a 2-D array of whole numbers"),
        ({"point_candidates": (duel.spawns[0][0],)}, r"point_candidates\[0\] .* is the tile of spawns"),
        ({"units": {"red_tank": DEFAULT_UNITS["tank"]}}, "units must be a dict with the keys"),
        ({"rules": {"max_steps": 5}}, "rules must be a tank.rules.Rules"),
    ]
    for change, message in cases:
        with pytest.raises(ScenarioError, match=message):
            dataclasses.replace(duel, **change)


def test_rules_and_units_changed_in_code_are_checked_with_the_workbooks_words(duel, tmp_path):
    for change, message in [
        ({"max_steps": 0}, "Rules: max_steps must be at least 1, got 0"),
        ({"max_steps": -10}, "max_steps must be at least 1"),
        ({"max_steps": 2.5}, "max_steps must be a whole number"),
        ({"max_steps": True}, "max_steps must be a number, got True"),
        ({"reward_kill": float("nan")}, "reward_kill must be finite"),
        ({"reward_kill": 1e300}, "reward_kill must be at most 1,000,000|reward_kill must be at most"),
        ({"friendly_fire": 2}, "friendly_fire must be 0 or 1"),
        ({"active_points": 5}, "active_points is 5 but the map has 0 point candidates"),
        ({"max_step": 5}, "unknown rule 'max_step'; it looks like 'max_steps' without its character 9"),
    ]:
        with pytest.raises(ScenarioError, match=message):
            duel.replace_rules(**change)
    # the workbook gives the same words, after the cell
    grid = template_map()
    write_scenario(tmp_path / "bad.xlsx", grid, rules={"max_steps": 0})
    with pytest.raises(ScenarioError, match=r"sheet 'rules' cell B2: max_steps must be at least 1, got 0"):
        load_scenario(tmp_path / "bad.xlsx")
    with pytest.raises(ScenarioError, match="UnitType 'tank': hp must be at most"):
        UnitType("tank", hp=1e300, move_interval=1, fire_cooldown=1, bullet_speed=1, bullet_damage=1)
    with pytest.raises(ScenarioError, match="UnitType 'tank': move_interval must be a number, got True"):
        UnitType("tank", hp=1, move_interval=True, fire_cooldown=1, bullet_speed=1, bullet_damage=1)
    # valid values of another type are taken as the workbook takes them
    rules = Rules(max_steps=np.int64(40), friendly_fire=1, reward_kill=2)
    assert (rules.max_steps, rules.friendly_fire, rules.reward_kill) == (40, True, 2.0)
    assert type(rules.max_steps) is int and type(rules.reward_kill) is float
    assert not duel.terrain.flags.writeable  # an edit after the checks cannot slip past them


# ---------------------------------------------------------------- seeds
@pytest.mark.parametrize("seed", [True, False, np.bool_(True), 1.0, "1", -1])
def test_a_seed_is_none_or_a_whole_number(seed):
    env = scoring_v0.parallel_env()
    with pytest.raises((TypeError, ValueError), match=r"reset\(seed=...\): a seed is None or a whole number >= 0"):
        env.reset(seed=seed)
    with pytest.raises((TypeError, ValueError), match=r"ScriptedBot\(seed=...\)"):
        ScriptedBot("easy", seed=seed)
    with pytest.raises((TypeError, ValueError), match=r"ScriptedBot\(seed=...\)"):
        BotController("easy", seed=seed)


def test_a_numpy_integer_seed_is_that_seed():
    a, b = scoring_v0.parallel_env(), scoring_v0.parallel_env()
    obs_a, _ = a.reset(seed=np.int64(3))
    obs_b, _ = b.reset(seed=3)
    assert all(np.array_equal(obs_a[k], obs_b[k]) for k in obs_a)


# ---------------------------------------------------------------- actions
def _actions(env, **special):
    return {a: special.get(a, np.zeros(3, np.float32)) for a in env.agents}


@pytest.mark.parametrize("bad", [
    np.array([True, False, True]), [True, 0.0, 0.0], (0.0, np.bool_(False), 1.0), np.array([1, 0, 0], dtype=bool),
])
def test_booleans_are_no_action_whichever_agent_sends_them(bad):
    env = battle_v0.parallel_env(controlled_teams=("red", "blue"))
    env.reset(seed=0)
    for agent in ("red_0", "blue_2"):
        with pytest.raises(ValueError, match=f"action of agent '{agent}' holds booleans"):
            env.step(_actions(env, **{agent: bad}))
    with pytest.raises(ValueError, match="holds booleans"):
        env.step({a: bad for a in env.agents})


def test_real_numbers_of_any_type_are_actions_equal_to_float32():
    kinds = [np.array([1, 0, -1]), [0.5, -0.5, 1], (np.float64(0.5), -0.5, 1.0), np.array([0.5, -0.5, 1.0], np.float16)]
    reference = scoring_v0.parallel_env()
    reference.reset(seed=1)
    for action in kinds:
        env = scoring_v0.parallel_env()
        env.reset(seed=1)
        ours = env.step({a: action for a in env.agents})
        theirs = reference.step({a: np.asarray(action, np.float32) for a in reference.agents})
        assert all(np.array_equal(ours[0][a], theirs[0][a]) for a in env.agents) and ours[1] == theirs[1]
        reference.reset(seed=1)


class _GradTensor:
    """Stands for a torch tensor that requires grad: numpy cannot read it (the tank package never imports torch)."""

    def __array__(self, dtype=None, copy=None):
        raise RuntimeError("Can't call numpy() on Tensor that requires grad. Use tensor.detach().numpy() instead.")


def test_an_unreadable_action_object_is_refused_naming_the_agent():
    env = scoring_v0.parallel_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action of agent 'red_1' cannot be read as a numeric array \(RuntimeError: .*detach"):
        env.step(_actions(env, red_1=_GradTensor()))
    env.step(_actions(env))  # still usable


def test_torch_tensors_are_arrays_or_refused_naming_the_agent():
    torch = pytest.importorskip("torch")
    env = scoring_v0.parallel_env()
    env.reset(seed=0)
    env.step(_actions(env, red_0=torch.tensor([0.5, 0.0, 1.0])))  # a plain CPU tensor is an array
    with pytest.raises(ValueError, match=r"action of agent 'red_0' cannot be read as a numeric array"):
        env.step(_actions(env, red_0=torch.zeros(3, requires_grad=True)))
    with pytest.raises(ValueError, match=r"action of agent 'red_2' holds booleans"):
        env.step(_actions(env, red_2=torch.tensor([True, False, True])))


# ---------------------------------------------------------------- messages that say what is wrong
def test_a_directory_is_not_a_scenario_or_a_record(tmp_path):
    with pytest.raises(ScenarioError, match="is a directory, not a scenario workbook"):
        scoring_v0.parallel_env(scenario=tmp_path)
    with pytest.raises(EpisodeFormatError, match="is a directory, not an episode record"):
        load_episode(tmp_path)


def test_a_name_that_is_nearly_a_code_says_which_character_differs(tmp_path):
    import openpyxl

    cases = [
        ("\uff32", r"'Ｒ'; it looks like 'R' but character 1 is 'Ｒ' \(U\+FF32 FULLWIDTH"),
        ("\u0412B", r"it looks like 'BB' but character 1 is 'В' \(U\+0412 CYRILLIC CAPITAL LETTER VE\), not 'B'"),
        ("R\u200b", r"it looks like 'R' with an extra character 2, '\\u200b' \(U\+200B ZERO WIDTH SPACE\)"),
        ("RB.", r"it looks like 'RB' with an extra character 3, '.'"),
    ]
    for code, message in cases:
        grid = template_map()
        grid[2][2] = code
        write_scenario(tmp_path / "m.xlsx", grid)
        with pytest.raises(ScenarioError, match=r"sheet 'map' cell C3: unknown tile code .*" + message):
            load_scenario(tmp_path / "m.xlsx")
    grid = template_map()
    grid[2][2] = "Q"  # not near any code: no guess
    write_scenario(tmp_path / "m.xlsx", grid)
    with pytest.raises(ScenarioError, match=r"unknown tile code 'Q' \(known"):
        load_scenario(tmp_path / "m.xlsx")
    write_scenario(tmp_path / "s.xlsx", template_map())
    workbook = openpyxl.load_workbook(tmp_path / "s.xlsx")
    workbook["units"].title = "elsewhere"  # openpyxl refuses a title that differs only in case from the sheet's own
    workbook["elsewhere"].title = "Units"
    workbook["rules"]["A3"] = "max_step"
    workbook.save(tmp_path / "s.xlsx")
    with pytest.raises(ScenarioError, match=r"missing sheet 'units' .*; sheet 'Units' looks like 'units' but "
                                            r"character 1 is 'U', not 'u'"):
        load_scenario(tmp_path / "s.xlsx")
    workbook["Units"].title = "elsewhere"
    workbook["elsewhere"].title = "units"
    workbook.save(tmp_path / "s.xlsx")
    with pytest.raises(ScenarioError, match=r"cell A3: unknown rule 'max_step'; it looks like 'max_steps'"):
        load_scenario(tmp_path / "s.xlsx")


# ---------------------------------------------------------------- recordings
@pytest.fixture(scope="module")
def record(tmp_path_factory):
    env = battle_v0.parallel_env(controlled_teams=("red", "blue"), max_cycles=15)
    result = run_episode(env, {a: BotController("easy", seed=1) for a in env.possible_agents}, seed=0, record=True)
    return save_episode(tmp_path_factory.mktemp("rec") / "ep.npz", result.episode)


def test_a_truncated_record_is_refused_and_closed(record, tmp_path):
    data = record.read_bytes()
    for cut in (len(data) // 2, len(data) - 30, 100):
        (tmp_path / "cut.npz").write_bytes(data[:cut])
        with warnings.catch_warnings():
            warnings.simplefilter("error", ResourceWarning)
            with pytest.raises(EpisodeFormatError, match="not a readable tank episode record"):
                load_episode(tmp_path / "cut.npz")
            gc.collect()  # an unclosed file warns here


def test_recorded_values_are_checked_against_the_spaces(record, tmp_path):
    episode = load_episode(record)
    assert episode.metadata["observation_bounds"] == [-1.0, 1.0]
    for name, spoil, message in [
        ("actions", lambda e: e.actions.__setitem__((0, 0, 0), 3.0), "'actions' holds values from .* outside its space"),
        ("actions", lambda e: e.actions.__setitem__((0, 0, 1), np.nan), "'actions' holds NaN"),
        ("observations", lambda e: e.observations.__setitem__((1, 0, 5), -7.0), "'observations' holds values"),
        ("rewards", lambda e: e.rewards.__setitem__((0, 1), np.inf), "'rewards' holds NaN or infinity"),
        ("alive", lambda e: e.alive.__setitem__((-1, 0), True) or e.alive.__setitem__((-2, 0), False),
         "left the game is back"),
    ]:
        spoilt = load_episode(record)
        spoil(spoilt)
        with pytest.raises(EpisodeFormatError, match=message):
            save_episode(tmp_path / f"{name}.npz", spoilt)
        np.savez_compressed(tmp_path / f"{name}_raw.npz", metadata=np.array(__import__("json").dumps(spoilt.metadata)),
                            **spoilt.arrays())
        with pytest.raises(EpisodeFormatError, match=message):
            load_episode(tmp_path / f"{name}_raw.npz")
