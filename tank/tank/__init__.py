"""tank: a Battle-City-style multi-agent PettingZoo environment (scoring and battle tasks).

    from tank import scoring_v0, battle_v0
    env = battle_v0.parallel_env(bot_difficulty="hard")
    scenario = tank.load_scenario("my_map.xlsx")
"""

from . import battle_v0, scoring_v0
from .observation import FEATURE_NAMES, SLOT_WIDTH, STATUS_NAMES, ObservationLayout
from .rules import ScenarioError
from .scenario import Scenario
from .views import IMAGE_CHANNELS
from .workbook import load_scenario

__all__ = [
    "FEATURE_NAMES",
    "IMAGE_CHANNELS",
    "SLOT_WIDTH",
    "STATUS_NAMES",
    "ObservationLayout",
    "Scenario",
    "ScenarioError",
    "battle_v0",
    "load_scenario",
    "scoring_v0",
]
__version__ = "0.1.0"
