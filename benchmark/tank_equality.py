"""Step-by-step equality of the tank package against another version of it (not a test).

A change meant to leave the game as it is (a refactor, a speed-up, stricter input checks) is
checked by playing the same random actions in both versions and comparing every step's
observations, rewards, terminations, truncations, infos (move mask, outcome) and ``state()``,
value for value, across episode resets:

    mkdir -p /tmp/oldtank && git archive main tank/tank | tar -x -C /tmp/oldtank
    python benchmark/tank_equality.py --reference /tmp/oldtank/tank/tank [--steps 6000] [--ignore-info KEY]

The four envs of benchmark/tank_speed.py are compared, plus both battle forms with the
paper's action mask on (``apply_action_mask=True``). Exit status 1 at the first difference.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tank_speed import import_reference, tank_envs  # noqa: E402


def masked_envs(package) -> dict:
    scoring, battle = package.scoring_v0, package.battle_v0
    return {
        "tank scoring, action mask": lambda: scoring.parallel_env(apply_action_mask=True),
        "tank battle (both teams agents), action mask": lambda: battle.parallel_env(
            controlled_teams=("red", "blue"), apply_action_mask=True, bot_difficulty="hard"),
    }


def difference(a, b, where: str) -> str | None:
    """Where ``a`` and ``b`` differ (nested dicts, tuples, arrays, numbers), or None."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)):
            return f"{where}: {type(a).__name__} vs {type(b).__name__}"
        if a.dtype != b.dtype or a.shape != b.shape or not np.array_equal(a, b, equal_nan=True):
            return f"{where}: arrays differ ({a.dtype}{a.shape} vs {b.dtype}{b.shape})"
        return None
    if isinstance(a, dict) and isinstance(b, dict):
        if list(a) != list(b):
            return f"{where}: keys {list(a)} vs {list(b)}"
        for key in a:
            found = difference(a[key], b[key], f"{where}[{key!r}]")
            if found:
                return found
        return None
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        if len(a) != len(b):
            return f"{where}: lengths {len(a)} vs {len(b)}"
        for k, (x, y) in enumerate(zip(a, b)):
            found = difference(x, y, f"{where}[{k}]")
            if found:
                return found
        return None
    if type(a) is not type(b) or a != b:
        return f"{where}: {a!r} ({type(a).__name__}) vs {b!r} ({type(b).__name__})"
    return None


def without_keys(output: tuple, keys: set[str]) -> tuple:
    """A reset's or step's output with ``keys`` left out of every agent's info."""
    *rest, infos = output
    return (*rest, {agent: {k: v for k, v in info.items() if k not in keys} for agent, info in infos.items()})


def compare(name: str, make_new, make_old, steps: int, ignore: set[str], seed: int = 0) -> str | None:
    new, old = make_new(), make_old()
    rng = np.random.default_rng(seed)
    episodes = 0
    for t in range(steps):
        if t == 0 or not new.agents:
            out_new, out_old = new.reset(seed=seed if t == 0 else None), old.reset(seed=seed if t == 0 else None)
            episodes += 1
            where = f"{name}, reset at step {t}"
        else:
            # random actions, sometimes on the exact edges and in the dead zone
            actions = {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in new.agents}
            for action in actions.values():
                if rng.random() < 0.1:
                    action[rng.integers(3)] = rng.choice([-1.0, 1.0, 0.0, 0.3, -0.3])
            out_new, out_old = new.step(actions), old.step({a: v.copy() for a, v in actions.items()})
            where = f"{name}, step {t}"
        if ignore:
            out_new = without_keys(out_new, ignore)
        found = difference(out_new, out_old, where) or difference(new.state(), old.state(), f"{where} state()")
        found = found or difference(new.agents, old.agents, f"{where} agents")
        if found:
            return found
    print(f"{name}: {steps} steps, {episodes} episodes: equal")
    return None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reference", type=Path, required=True, metavar="DIR", help="the other tank/tank folder")
    parser.add_argument("--steps", type=int, default=6000, help="steps per env")
    parser.add_argument("--ignore-info", action="append", default=[], metavar="KEY",
                        help="an info key that only the new version has, left out of the comparison")
    args = parser.parse_args()

    import tank

    old_package = import_reference(args.reference)
    new_envs = {**tank_envs(tank), **masked_envs(tank)}
    old_envs = {**tank_envs(old_package), **masked_envs(old_package)}
    for name, make_new in new_envs.items():
        found = compare(name, make_new, old_envs[name], args.steps, set(args.ignore_info))
        if found:
            print(f"DIFFERENT: {found}")
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
