"""benchmark/tank_speed.py: which envs it times back to back (their ratios pair samples taken together)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmark"))
import tank_speed  # noqa: E402


def test_each_env_is_timed_beside_the_envs_it_is_compared_with():
    names = [tank_speed.REFERENCE, "tank scoring (3 tanks)", "tank battle (3 v 3 easy bot)",
             "tank scoring, paper's rules", "tank battle, paper's rules (easy bot)",
             tank_speed.OLD + "tank scoring (3 tanks)", tank_speed.OLD + "tank battle (3 v 3 easy bot)"]
    names += [f"{tank_speed.RULES_PREFIX}{row}" for row in range(len(tank_speed.RULE_STEPS))]
    groups = tank_speed.timing_groups(names)
    assert sorted(name for group in groups for name in group) == sorted(names)  # each name once
    assert [tank_speed.REFERENCE] in groups
    scoring = ["tank scoring (3 tanks)", "tank scoring, paper's rules", tank_speed.OLD + "tank scoring (3 tanks)"]
    assert scoring in groups
    rule_groups = [[int(name[len(tank_speed.RULES_PREFIX):]) for name in group] for group in groups
                   if group[0].startswith(tank_speed.RULES_PREFIX)]
    # the rows of one map and env options (each row switches one more rule off) are timed together
    assert rule_groups == [[0, 1, 2], [3, 4, 5, 6], [7, 8, 9, 10]]
