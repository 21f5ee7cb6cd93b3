"""Scoring task (paper Sec. 6.2): three red tanks collect scoring points for 500 steps.

Ten candidate positions on the map, three points active at once; +2 for touching one
(it respawns at another free candidate) and a dense reward for getting closer to the
nearest point. ``parallel_env()``, ``env()`` and ``raw_env`` as in PettingZoo; options:
see :class:`tank.env.TankEnv`.
"""

from .env import make_task
from .tasks import TASKS

parallel_env, raw_env, env = make_task(TASKS["scoring"])
