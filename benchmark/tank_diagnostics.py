"""Three diagnostics behind docs/matd3.md#tank and docs/results.md's tank section.

    python benchmark/tank_diagnostics.py actions CHECKPOINT      # is the actor saturated / state-dependent?
    python benchmark/tank_diagnostics.py moves CHECKPOINT [--noise 0.3] [--by-distance]   # why do the tanks not move?
    python benchmark/tank_diagnostics.py critic CHECKPOINT [--lr 5e-4] [--no-image] [--updates 1200]

``actions``: the checkpoint's deterministic actions on the 20 evaluation start states (seed
10,000): mean |move_x|, |move_y|, and for agent 0 the nearest point's relative position beside
its action (a saturated actor gives the same action everywhere).

``moves``: 20 evaluation episodes (seed 10,000) of the checkpoint's policy, deterministic or with
Gaussian action noise of standard deviation ``--noise``: the team return, and what each live tank's
executed action did at each step, told apart by the game's move rule (docs/tank.md, "One step"):
it moved; no direction (the joystick's dead zone, also after the mask zeroed a component); the
tile it points to is a wall (only without the action mask) or holds a tank; or that tile is
free and it still did not move, which on a map with ``move_interval`` 1 means another tank
wanted the same tile and won it (the game draws one claimant; before commit b5d195d neither moved). Beside that, what the policy itself asked for (its action
before the noise and the mask): a direction that shrinks the Manhattan distance to the nearest
point, another direction, or the dead zone. ``--by-distance`` also splits the outcomes by the
tank's distance (tiles) to the nearest point.

``critic``: can the checkpoint's critic (every agent's first critic, as saved) learn which way is
good from uniformly random data? A checkpoint of a run that made no update holds the script's
freshly initialised critic:

    python cleanrl_marl/matd3.py --env tank_scoring --total-timesteps 8 --eval-interval 0 --save-model

20,000
random transitions (8 copies x 2,500 steps), then critic-only updates at batch 512 (the targets
use random next actions, i.e. the random policy's values). Every 400 updates, on 512 states
sampled from the same buffer (not held out: the buffer's 40 episodes are all it has seen): how
often agent 0's Q is highest for the main direction toward the nearest point (the axis farther
off; chance 0.25), how often its highest-Q direction shrinks the distance at all (off both axes,
two directions do; chance about 0.45), and the main direction's Q advantage over the mean of the four.
"""

from __future__ import annotations

import argparse
import copy

import numpy as np
import torch

from cleanrl_marl.buffers import ReplayBuffer
from cleanrl_marl.checkpoints import load_checkpoint
from cleanrl_marl.evaluation import INFERENCE_THREADS, make_eval_env
from tank import scoring_v0
from tank.game import COL_STEP, ROW_STEP, action_direction
from tank.views import IMAGE_CHANNELS, WINDOW

DIRECTIONS = torch.tensor([[0.0, 1.0], [1.0, 0.0], [0.0, -1.0], [-1.0, 0.0]])  # up, right, down, left


def nearest_point_direction(obs: np.ndarray, layout) -> tuple[np.ndarray, np.ndarray]:
    """(relative (row, col) of the nearest point, index into DIRECTIONS of the way toward it)."""
    features, _ = layout.split(obs)
    first = layout.slot_offset("points") // features.shape[-1]
    relative = features[:, first:, 4:6]
    near = relative[np.arange(len(obs)), np.abs(relative).sum(-1).argmin(1)]
    horizontal = np.abs(near[:, 1]) >= np.abs(near[:, 0])
    return near, np.where(horizontal, np.where(near[:, 1] > 0, 1, 3), np.where(near[:, 0] < 0, 0, 2))


def shrinking_directions(near: np.ndarray) -> np.ndarray:
    """(N, 4) bool, indexed like DIRECTIONS: which moves shrink the Manhattan distance to the nearest point.

    Two directions do when the point is off both axes, so "the one direction toward it" undercounts."""
    return np.stack([near[:, 0] < 0, near[:, 1] > 0, near[:, 0] > 0, near[:, 1] < 0], axis=1)


def map_shape(checkpoint) -> tuple[int, int]:
    """(height, width) of the checkpoint's scoring map (relative positions are divided by size - 1)."""
    game = scoring_v0.parallel_env(scenario=checkpoint.args.get("scenario")).game
    return game.height, game.width


def show_actions(path: str) -> None:
    checkpoint = load_checkpoint(path)
    envs = make_eval_env(checkpoint, 20)
    obs = envs.reset(seed=10_000)
    actions = checkpoint.policy()(obs)
    moves = np.abs(np.concatenate(actions)[:, :2])
    print(f"mean |move_x| {moves[:, 0].mean():.2f}, |move_y| {moves[:, 1].mean():.2f}")
    near, _ = nearest_point_direction(obs[0], envs.observation_layouts[0])
    print("agent 0: nearest point (rel_row, rel_col) -> action (move_x, move_y); move_y > 0 is up")
    for k in range(6):
        print(f"  {np.round(near[k], 2)} -> {np.round(actions[0][k, :2], 2)}")


CENTRE = WINDOW // 2
# the image tile next to the tank (at the window's centre) in each direction, in the game's direction order
NEIGHBOURS = tuple((CENTRE + row, CENTRE + col) for row, col in zip(ROW_STEP, COL_STEP))
WALLS = [IMAGE_CHANNELS.index(name) for name in ("stone", "brick")]
UNITS = [IMAGE_CHANNELS.index(name) for name in ("friendly_units", "enemy_units")]
MOVE_OUTCOMES = ("moved", "no direction", "into a wall", "into a tank", "contested tile")


def move_outcome(obs: np.ndarray, executed: np.ndarray, next_obs: np.ndarray, layout) -> str:
    """Which of MOVE_OUTCOMES one tank's executed action had, from its observations before and after."""
    own = layout.slot_offset("friendly_tanks") + 2  # the own tank's (row, col) features
    if not np.array_equal(obs[own : own + 2], next_obs[own : own + 2]):
        return "moved"
    direction = action_direction(float(executed[0]), float(executed[1]))
    if direction is None:
        return "no direction"
    _, image = layout.split(obs[None])
    next_tile = (slice(None), *NEIGHBOURS[direction])
    if image[0, WALLS][next_tile].any():
        return "into a wall"  # only without the action mask, which zeroes such moves
    if image[0, UNITS][next_tile].any():
        return "into a tank"  # (or a base)
    return "contested tile"


def classify_moves(path: str, noise: float, by_distance: bool = False) -> None:
    checkpoint = load_checkpoint(path)
    envs = make_eval_env(checkpoint, 20)
    policy, rng, layout = checkpoint.policy(), np.random.default_rng(0), envs.observation_layouts[0]
    counts, team_return = dict.fromkeys(MOVE_OUTCOMES, 0), np.zeros(envs.num_envs)
    intents = dict.fromkeys(("toward the nearest point", "away or across", "dead zone"), 0)
    per_distance: dict[int, dict[str, int]] = {}  # tiles to the nearest point (8: 8 or more) -> counts
    tiles_per_unit = np.array(map_shape(checkpoint)) - 1.0
    finished = np.zeros(envs.num_envs, dtype=bool)
    obs = envs.reset(seed=10_000)
    while not finished.all():
        wanted = policy(obs)
        actions = [np.clip(a + rng.normal(0.0, noise, a.shape), -1.0, 1.0).astype(np.float32) if noise else a
                   for a in wanted]
        next_obs, rewards, terminations, truncations, infos = envs.step(actions)
        real_next = infos["real_next_observations"]
        for j, executed in enumerate(infos["executed_actions"]):
            near = nearest_point_direction(obs[j], layout)[0]
            shrinking = shrinking_directions(near)
            tiles = np.rint(np.abs(near) * tiles_per_unit).sum(1).astype(int)
            for k in np.flatnonzero(~finished & ~terminations[:, j]):  # live tanks of first episodes
                outcome = move_outcome(obs[j][k], executed[k], real_next[j][k], layout)
                counts[outcome] += 1
                bucket = per_distance.setdefault(min(int(tiles[k]), 8), dict.fromkeys(MOVE_OUTCOMES, 0))
                bucket[outcome] += 1
                direction = action_direction(float(wanted[j][k, 0]), float(wanted[j][k, 1]))
                intents["dead zone" if direction is None else
                        "toward the nearest point" if shrinking[k, direction] else "away or across"] += 1
        team_return += np.where(finished, 0.0, rewards.sum(1))
        finished |= np.all(terminations | truncations, axis=1)
        obs = next_obs
    total = sum(counts.values())
    print(f"noise {noise}: team return {team_return.mean():.2f} (20 episodes); tank steps: "
          + ", ".join(f"{name} {count / total:.0%}" for name, count in counts.items()))
    print("the policy's own action (before noise and mask): "
          + ", ".join(f"{name} {count / total:.0%}" for name, count in intents.items()))
    if by_distance:
        for tiles, bucket in sorted(per_distance.items()):
            n = sum(bucket.values())
            print(f"  {tiles}{'+' if tiles == 8 else ''} tiles from the nearest point ({n} steps): "
                  + ", ".join(f"{name} {count / n:.0%}" for name, count in bucket.items() if count))


def check_critic(path: str, lr: float, zero_image: bool, updates: int) -> None:
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    checkpoint = load_checkpoint(path)
    envs = make_eval_env(checkpoint, 8)
    n, layout, joint_action = envs.num_agents, envs.observation_layouts[0], sum(envs.action_sizes)
    buffer = ReplayBuffer(40_000, envs.observation_sizes, layout.image_shape, joint_action, n, 8, "cpu")
    obs = envs.reset(seed=0)
    for _ in range(2_500):
        actions = rng.uniform(-1, 1, (8, joint_action)).astype(np.float32)
        next_obs, rewards, terminations, truncations, infos = envs.step(np.split(actions, n, axis=1))
        buffer.add(np.concatenate(obs, 1), np.concatenate(infos["real_next_observations"], 1),
                   np.concatenate(infos["executed_actions"], 1), rewards, terminations,
                   episode_ended=np.all(terminations | truncations, axis=1))
        obs = next_obs

    size = envs.observation_sizes[0]

    def prepare(stored):  # the buffer's StoredObservations -> flat rows (B, joint_obs), the image zeroed if asked
        joint_obs = stored.joint_rows()
        if zero_image:
            joint_obs = joint_obs.clone().view(len(joint_obs), n, size)
            joint_obs[:, :, layout.n_features:] = 0.0
            joint_obs = joint_obs.view(len(joint_obs), -1)
        return joint_obs

    # the saved program of every agent's critic 1: (joint_obs (B, J), joint_actions (n, B, A)) -> (n, B);
    # its parameters train like the script's network's (no script is imported)
    critic = checkpoint.critic_1
    target = copy.deepcopy(critic)
    optimizer = torch.optim.Adam(critic.parameters(), lr=lr)
    probe = prepare(buffer.sample(512, np.random.default_rng(99))[0])
    near, good = nearest_point_direction(probe[:, :size].numpy(), layout)
    shrinking = shrinking_directions(near)
    for update in range(updates + 1):
        o, next_o, a, r, done = buffer.sample(512, rng)
        with torch.no_grad():
            random_next = (torch.rand(512, joint_action) * 2 - 1).expand(n, -1, -1)
            y = r + 0.95 * (1 - done) * target(prepare(next_o), random_next)
        loss = ((critic(prepare(o), a.expand(n, -1, -1)) - y) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        with torch.no_grad():
            for param, target_param in zip(critic.parameters(), target.parameters()):
                target_param.lerp_(param, 0.01)  # the soft update, tau 0.01
        if update % 400 == 0:
            with torch.no_grad():
                q = []
                for direction in DIRECTIONS:
                    joint = torch.zeros(n, 512, joint_action)
                    joint[:, :, :2] = direction  # agent 0's move; the others stand still
                    q.append(critic(probe, joint)[0])
            q = torch.stack(q, 1).numpy()
            accuracy = (q.argmax(1) == good).mean()
            closer = shrinking[np.arange(512), q.argmax(1)].mean()
            advantage = (q[np.arange(512), good] - q.mean(1)).mean()
            print(f"update {update:5d}: loss {loss.item():.4f}, argmax is the main direction {accuracy:.2f} "
                  f"(chance 0.25), argmax shrinks the distance {closer:.2f} (chance {shrinking.mean():.2f}), "
                  f"main direction's advantage {advantage:.3f}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    actions = commands.add_parser("actions", help="the checkpoint's actions on the evaluation start states")
    actions.add_argument("checkpoint")
    moves = commands.add_parser("moves", help="what the tanks' executed actions did in evaluation episodes")
    moves.add_argument("checkpoint")
    moves.add_argument("--noise", type=float, default=0.0, help="std of Gaussian action noise (0: deterministic)")
    moves.add_argument("--by-distance", action="store_true", help="also the outcomes per distance to the nearest point")
    critic = commands.add_parser("critic", help="offline critic learning check on random data")
    critic.add_argument("checkpoint", help="whose first critic to train (a run with no updates: a fresh one)")
    critic.add_argument("--lr", type=float, default=5e-4)
    critic.add_argument("--no-image", action="store_true", help="zero the image part of every observation")
    critic.add_argument("--updates", type=int, default=1200)
    args = parser.parse_args()
    if args.command != "critic":  # playing only (the critic check trains)
        torch.set_num_threads(INFERENCE_THREADS)
    if args.command == "actions":
        show_actions(args.checkpoint)
    elif args.command == "moves":
        classify_moves(args.checkpoint, args.noise, args.by_distance)
    else:
        check_critic(args.checkpoint, args.lr, args.no_image, args.updates)


if __name__ == "__main__":
    main()
