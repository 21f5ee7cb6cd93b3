"""Battle task: red and blue, three tanks and a base each; a team wins by destroying every
enemy tank or the enemy base. By default the red tanks are the agents and the blue team is
driven by the built-in scripted bot (``bot_difficulty="easy"`` or ``"hard"``); pass
``controlled_teams=("red", "blue")`` to control both. ``parallel_env()``, ``env()`` and
``raw_env`` as in PettingZoo; options: see :class:`tank.env.TankEnv`.
"""

from .env import make_task
from .tasks import TASKS

parallel_env, raw_env, env = make_task(TASKS["battle"])
