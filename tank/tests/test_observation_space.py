"""Every observation and state lies inside the space the env declares: on every shipped map, under every
combination of the observation rules, in random and scripted play, and for a tank that never moves."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

import tank
from tank.env import TankEnv
from tank.observation import STATUS_NAMES
from tank.rules import STALL_STEPS, ScenarioError
from tank.workbook import load_scenario

SHIPPED = sorted((Path(tank.__file__).parent / "scenarios").glob("*.xlsx"))
OBSERVATION_RULES = ("observe_status", "observe_stall", "observe_lines")
STAND_STILL = np.zeros(3, np.float32)  # no move, no shot


def rule_combinations(scenario):
    """The scenario under every valid setting of the observation rules (stall and lines need the status slot)."""
    for values in itertools.product((False, True), repeat=len(OBSERVATION_RULES)):
        try:
            yield scenario.replace_rules(**dict(zip(OBSERVATION_RULES, values)))
        except ScenarioError:
            continue


def assert_inside(env, observations, where):
    for agent, observation in observations.items():
        space = env.observation_space(agent)
        outside = np.flatnonzero((observation < space.low) | (observation > space.high))
        assert observation.dtype == space.dtype and not outside.size, (
            f"{where}: {agent}'s observation leaves its space at {outside[:5]}: {observation[outside[:5]]}")
        assert space.contains(observation)
    assert env.state_space.contains(env.state()), f"{where}: the state leaves its space"


def play(env, seed, policy):
    """One episode; every observation, the final one included, checked against the spaces."""
    observations, infos = env.reset(seed=seed)
    assert_inside(env, observations, f"seed {seed}, reset")
    step = 0
    while env.agents:
        step += 1
        observations, _, _, _, infos = env.step({agent: policy(env, agent) for agent in env.agents})
        assert_inside(env, observations, f"seed {seed}, step {step}")
    return step


def random_action(env, agent):
    return env.action_space(agent).sample()


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_random_and_scripted_play_stay_inside_the_spaces(path):
    for k, scenario in enumerate(rule_combinations(load_scenario(path).replace_rules(max_steps=120))):
        two_teams = all(scenario.spawns)
        lineups = [("red", "blue"), ("red",)] if two_teams else [("red",)]  # ("red",) on battle: the bot is blue
        for teams in lineups:
            env = TankEnv(scenario, controlled_teams=teams)
            env.action_space(env.possible_agents[0]).seed(k)
            play(env, seed=k, policy=random_action)


@pytest.mark.parametrize("name", ["scoring.xlsx", "maze_scoring.xlsx"])
def test_a_tank_that_never_moves_reads_its_stall_inside_the_space(name):
    """The shipped scoring maps observe the stall: it grows 1.0 per STALL_STEPS steps stood, to max_steps over
    STALL_STEPS at the last step, and the space says so."""
    scenario = load_scenario(Path(tank.__file__).parent / "scenarios" / name)
    assert scenario.rules.observe_stall
    env = TankEnv(scenario)
    index = env.observation_layout.slot_offset("status") + STATUS_NAMES.index("stalled")
    readings = []
    observations, _ = env.reset(seed=0)
    while env.agents:
        observations, *_ = env.step({agent: STAND_STILL for agent in env.agents})
        assert_inside(env, observations, f"step {len(readings) + 1}")
        readings.append(observations[env.possible_agents[0]][index])
    assert readings[59] == pytest.approx(60 / STALL_STEPS)  # 60 idle steps: 3.0, beyond 1, inside the space
    assert readings[-1] == pytest.approx(scenario.rules.max_steps / STALL_STEPS)
    assert env.observation_space(env.possible_agents[0]).high[index] == readings[-1]
    others = np.delete(np.arange(env.observation_layout.size), index)
    assert (env.observation_space(env.possible_agents[0]).high[others] == 1).all()  # every other number in [-1, 1]
