"""How strong the scripted bots are: each difficulty against uniformly random red play.

    python benchmark/tank_bots.py [--episodes 20]

Battle map, the bot drives blue, red's three tanks take uniformly random actions (seeded);
episode k uses seed k. Prints wins, draws and losses of the bot and the mean episode length.
"""

from __future__ import annotations

import argparse

import numpy as np

from tank import battle_v0


def bot_against_random(difficulty: str, episodes: int) -> tuple[dict[str, int], float]:
    outcomes = {"bot wins": 0, "draws": 0, "bot loses": 0}
    lengths = []
    for seed in range(episodes):
        env = battle_v0.parallel_env(bot_difficulty=difficulty)
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        steps = 0
        while env.agents:
            _, _, _, _, infos = env.step({agent: rng.uniform(-1, 1, 3).astype(np.float32) for agent in env.agents})
            steps += 1
        winner = next(iter(infos.values()))["outcome"]["winner"]  # the last step's outcome info
        outcomes["draws" if winner == "draw" else "bot wins" if winner == "blue" else "bot loses"] += 1
        lengths.append(steps)
        env.close()
    return outcomes, float(np.mean(lengths))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args()
    for difficulty in ("easy", "hard"):
        outcomes, mean_length = bot_against_random(difficulty, args.episodes)
        print(f"{difficulty}: {outcomes}, {mean_length:.0f} steps on average")


if __name__ == "__main__":
    main()
