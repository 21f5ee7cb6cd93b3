"""People's battle task: the battle game on a map and rules made for people to play
(``people_battle.xlsx``: a longer brick maze, sturdier tanks that fire less often, rounds of 600
steps; docs/tank.md, "Bots that play as people do"). Red and blue, three tanks and a base each;
by default the red tanks are the agents and blue is driven by the built-in scripted bot
(``bot_difficulty``: ``tank.bots.DIFFICULTIES``). ``parallel_env()``, ``env()`` and ``raw_env``
as in PettingZoo; options: see :class:`tank.env.TankEnv`.
"""

from .env import make_task
from .tasks import TASKS

parallel_env, raw_env, env = make_task(TASKS["people_battle"])
