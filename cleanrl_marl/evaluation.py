"""Roll out a deterministic policy, and save / load checkpoints without running foreign code.

    python -m cleanrl_marl.evaluation runs/simple_spread__matd3__1__1700000000/matd3.cleanrl_model --episodes 20

The algorithm scripts use :func:`rollout` for their evaluations and :func:`save_checkpoint` for
``--save-model``; everything that reads a checkpoint (this module's CLI, the tank play tool,
the Q-bias tool) uses :func:`load_checkpoint`. No library module imports a script.

A checkpoint is a ``torch.save`` of plain values only, loaded with ``torch.load(weights_only=True)``:

- ``format``, ``algorithm``, ``args`` (the run's arguments), ``agents``, ``observation_sizes``,
  ``action_sizes``;
- ``state_dicts``: the script's networks by name (``actors`` is a list, one per agent), to resume
  or inspect training;
- ``actor_programs``: one ``torch.export`` program per agent (bytes) mapping a batch of the
  agent's observations to actions in [-1, 1], and ``critic_1_program``: every agent's first
  critic, ``(joint_obs (B, J), joint_actions (n_agents, B, A)) -> (n_agents, B)``. Programs are
  graphs of tensor operations, not pickled code, so a shared checkpoint runs nothing but them,
  and a script whose networks were edited still loads.
"""

from __future__ import annotations

import argparse
import copy
import io
import os
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch

from cleanrl_marl.envs import EpisodeStats, VecEnv, env_spec, make_env

CHECKPOINT_FORMAT = 1
REQUIRED_KEYS = ("format", "algorithm", "args", "agents", "observation_sizes", "action_sizes",
                 "state_dicts", "actor_programs", "critic_1_program")
Policy = Callable[[list[np.ndarray]], list[np.ndarray]]
"""Per-agent observation arrays (num_envs, obs_i) -> per-agent actions (num_envs, act_i) in [-1, 1]."""


def policy_from_actors(actors: Sequence[Callable], device: str | torch.device = "cpu") -> Policy:
    """The deterministic joint policy of per-agent actors (modules or loaded programs)."""

    def policy(observations: list[np.ndarray]) -> list[np.ndarray]:
        with torch.no_grad():
            return [actor(torch.as_tensor(obs, dtype=torch.float32, device=device)).cpu().numpy()
                    for actor, obs in zip(actors, observations)]

    return policy


def with_noise(policy: Policy, std: float, rng: np.random.Generator) -> Policy:
    """``policy`` with Gaussian noise of standard deviation ``std`` added to every action, clipped to
    [-1, 1]: the exploration of a training run (``--exploration-noise``), for evaluating it beside the
    deterministic policy."""
    if not std >= 0:
        raise ValueError(f"noise standard deviation must be >= 0, got {std}")

    def noisy(observations: list[np.ndarray]) -> list[np.ndarray]:
        return [np.clip(action + rng.normal(0.0, std, action.shape), -1.0, 1.0).astype(np.float32)
                for action in policy(observations)]

    return noisy


def rollout(policy: Policy, envs: VecEnv, seed: int | None = None,
            on_step: Callable[[VecEnv], None] | None = None) -> EpisodeStats:
    """One episode in every copy of ``envs`` under ``policy``, reset with ``seed``.

    Returns the statistics of each copy's first episode (copies whose episode ends early wait
    for the others; their later episodes are not counted, so short episodes are not favoured).
    ``on_step(envs)`` runs after the reset and after every step (e.g. to grab video frames).
    """
    obs = envs.reset(seed=seed)
    finished = np.zeros(envs.num_envs, dtype=bool)
    rows: dict[int, tuple] = {}
    if on_step is not None:
        on_step(envs)
    while not finished.all():
        obs, _, terminations, truncations, infos = envs.step(policy(obs))
        if on_step is not None:
            on_step(envs)
        if "episodes" in infos:
            episodes = infos["episodes"]
            ended = np.flatnonzero(np.all(terminations | truncations, axis=1))
            for row, k in enumerate(ended):
                if not finished[k]:
                    rows[k] = (episodes.team_return[row], episodes.agent_returns[row], episodes.length[row],
                               episodes.outcomes[row])
            finished[ended] = True
    team_return, agent_returns, length, outcomes = zip(*(rows[k] for k in range(envs.num_envs)))
    return EpisodeStats(np.array(team_return), np.stack(agent_returns), np.array(length), list(outcomes))


def outcome_rates(outcomes: Sequence[Any]) -> dict[str, float] | None:
    """The shares of episodes that red won, drew and lost (``win_rate``, ``draw_rate``, ``loss_rate``), from
    the tank battle outcomes of :class:`EpisodeStats`; None where the env reports no winner (scoring, MPE)."""
    winners = [outcome.get("winner") for outcome in outcomes if outcome is not None]
    if not any(winner is not None for winner in winners):
        return None
    n = len(outcomes)
    return {"win_rate": winners.count("red") / n, "draw_rate": winners.count("draw") / n,
            "loss_rate": winners.count("blue") / n}


class Evaluation:
    """The scripts' periodic evaluation of the deterministic policy, logged to TensorBoard.

    ``eval/episodic_return``: the mean team return of ``episodes`` episodes (one per env copy) of the
    training env, from the same start states at every evaluation (``seed``), so evaluations compare
    policies only. Where the env has an opponent team (tank battle), also the win, draw and loss rates
    against the training opponent (``eval/win_rate`` ...; in a curriculum, the stage's at that step)
    and against each scripted bot (``eval/bot_easy/win_rate`` ..., a bot that is the training
    opponent is not played twice). Each opponent's envs are made when first played.
    """

    def __init__(self, env_id: str, episodes: int, seed: int, **env_options: Any):
        self.env_id, self.episodes, self.seed, self.env_options = env_id, episodes, seed, env_options
        self.stages: list[tuple[int, str | None]] = [(0, env_options.get("opponent"))]
        self.bots: tuple[str, ...] = ()
        if env_spec(env_id).opponents:
            from cleanrl_marl.opponents import BOT_OPPONENTS, DEFAULT_OPPONENT, parse_schedule  # tank ids only

            schedule = parse_schedule(env_options.get("opponent") or DEFAULT_OPPONENT)
            self.stages, self.bots = [(stage.start, str(stage)) for stage in schedule], BOT_OPPONENTS
        self.envs: dict[str | None, VecEnv] = {}  # by opponent

    def _envs(self, opponent: str | None) -> VecEnv:
        if opponent not in self.envs:
            options = {**self.env_options, "opponent": opponent} if opponent else self.env_options
            self.envs[opponent] = make_env(self.env_id, self.episodes, **options)
        return self.envs[opponent]

    def __call__(self, policy: Policy, writer: Any, global_step: int) -> EpisodeStats:
        """Evaluate ``policy``, log it at ``global_step``, and return the training env's statistics."""
        opponent = [opponent for start, opponent in self.stages if start <= global_step][-1]
        stats = rollout(policy, self._envs(opponent), seed=self.seed)
        writer.add_scalar("eval/episodic_return", stats.team_return.mean(), global_step)
        self._log_outcomes(writer, "eval", stats, global_step)
        for bot in self.bots:
            bot_stats = stats if bot == opponent else rollout(policy, self._envs(bot), seed=self.seed)
            self._log_outcomes(writer, f"eval/{bot.replace(':', '_')}", bot_stats, global_step)
        return stats

    @staticmethod
    def _log_outcomes(writer: Any, prefix: str, stats: EpisodeStats, global_step: int) -> None:
        for key, value in (outcome_rates(stats.outcomes) or {}).items():
            writer.add_scalar(f"{prefix}/{key}", value, global_step)

    def close(self) -> None:
        for envs in self.envs.values():
            envs.close()


def save_video(frames: Sequence[np.ndarray], path: str | Path, writer: Any = None, tag: str = "eval/video",
               global_step: int = 0, fps: int = 8) -> None:
    """Write RGB frames (H, W, 3) as an animated GIF at ``path``; with a TensorBoard ``writer``, log it
    under ``tag`` too (TensorBoard's Images tab plays GIFs)."""
    from PIL import Image
    from tensorboard.compat.proto.summary_pb2 import Summary

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(np.asarray(frame, dtype=np.uint8)) for frame in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    if writer is not None:
        height, width = images[0].height, images[0].width
        image = Summary.Image(height=height, width=width, colorspace=3, encoded_image_string=path.read_bytes())
        # what SummaryWriter.add_video writes, without its moviepy dependency
        writer._get_file_writer().add_summary(Summary(value=[Summary.Value(tag=tag, image=image)]), global_step)


def _exported(module: torch.nn.Module, example_inputs: tuple, batch_dims: Sequence[int]) -> bytes:
    """``module`` as a ``torch.export`` program with a dynamic batch size, serialised to bytes."""
    module = copy.deepcopy(module).cpu().eval()
    example_inputs = tuple(x.cpu() for x in example_inputs)
    batch = torch.export.Dim("batch", min=1, max=1 << 24)
    dynamic = tuple({dim: batch} for dim in batch_dims)
    program = torch.export.export(module, example_inputs, dynamic_shapes=dynamic)
    buffer = io.BytesIO()
    torch.export.save(program, buffer)
    return buffer.getvalue()


def save_checkpoint(path: str | Path, algorithm: str, args: Any, envs: VecEnv, actors: Sequence[torch.nn.Module],
                    critic_1: torch.nn.Module, state_dicts: dict[str, Any]) -> None:
    """Write a checkpoint (see the module docstring), making its folder where needed. ``args`` is the script's ``Args``."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    example_batch = 4  # any size above 1: a size-1 example would be specialised by the export
    actor_programs = [
        _exported(actor, (torch.zeros(example_batch, size),), [0]) for actor, size in zip(actors, envs.observation_sizes)
    ]
    critic_inputs = (torch.zeros(example_batch, sum(envs.observation_sizes)),
                     torch.zeros(envs.num_agents, example_batch, sum(envs.action_sizes)))
    partial = Path(f"{path}.partial")  # written whole, then renamed: a pool reading the folder never sees half a file
    torch.save({
        "format": CHECKPOINT_FORMAT, "algorithm": algorithm, "args": dict(vars(args)), "agents": list(envs.agents),
        "observation_sizes": list(envs.observation_sizes), "action_sizes": list(envs.action_sizes),
        "state_dicts": {name: _to_cpu(value) for name, value in state_dicts.items()},
        "actor_programs": actor_programs, "critic_1_program": _exported(critic_1, critic_inputs, [0, 1]),
    }, partial)
    os.replace(partial, path)


def _to_cpu(value: Any) -> Any:
    if isinstance(value, torch.Tensor):
        return value.cpu()
    if isinstance(value, dict):
        return {key: _to_cpu(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_cpu(item) for item in value]
    return value


@dataclass
class Checkpoint:
    """A loaded checkpoint: its plain values, the actors and every agent's first critic (on CPU)."""

    info: dict[str, Any]
    actors: list[Callable[[torch.Tensor], torch.Tensor]]
    critic_1: Callable[[torch.Tensor, torch.Tensor], torch.Tensor]

    @property
    def args(self) -> dict[str, Any]:
        return self.info["args"]

    @property
    def agents(self) -> list[str]:
        return list(self.info["agents"])

    def policy(self) -> Policy:
        return policy_from_actors(self.actors)


INFERENCE_THREADS = 1
"""torch threads of the commands that only play a checkpoint (evaluation, play, the benchmark tools): their
batches of a few observations gain little from a second thread (20 tank episodes on an idle 2-core machine:
9.4 s with 2, 10.1 s with 1), and with the cores busy, as beside a training run, two threads that wait for
each other take ten times as long (182 s against 18 s beside two training runs; docs/tank.md#opponents-self-play)."""


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Read a checkpoint written by ``--save-model``; refuse files that carry pickled objects."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        info = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        raise ValueError(
            f"{path}: refused: the file holds pickled Python objects, not only plain values and tensors, so "
            f"loading it could run code it carries. cleanrl-marl checkpoints never do; this one was not written "
            f"by --save-model (or by an older version). Details: {str(error).splitlines()[-1]}"
        ) from None
    if not isinstance(info, dict) or any(key not in info for key in REQUIRED_KEYS):
        missing = [key for key in REQUIRED_KEYS if not isinstance(info, dict) or key not in info]
        raise ValueError(f"{path} is not a cleanrl-marl checkpoint: missing keys {missing}")
    if info["format"] != CHECKPOINT_FORMAT:
        raise ValueError(f"{path}: checkpoint format {info['format']!r}, this version reads {CHECKPOINT_FORMAT}")

    def program(data: bytes):
        return torch.export.load(io.BytesIO(data)).module()

    return Checkpoint(info, [program(data) for data in info["actor_programs"]], program(info["critic_1_program"]))


def make_eval_env(checkpoint: Checkpoint, num_envs: int, env_id: str | None = None, **env_kwargs: Any) -> VecEnv:
    """Envs like the checkpoint's training envs (id, reward mode, episode length, scenario, mask)."""
    run_args = checkpoint.args
    options = {"reward_mode": run_args.get("reward_mode"), "mpe_backend": run_args.get("mpe_backend", "batched"),
               "max_cycles": run_args.get("max_cycles"), "scenario": run_args.get("scenario"),
               "action_mask": run_args.get("action_mask", True)}
    envs = make_env(env_id or run_args["env"], num_envs, **{**options, **env_kwargs})
    if envs.agents != checkpoint.agents:
        raise ValueError(f"checkpoint agents {checkpoint.agents} do not match the env's agents {envs.agents}")
    return envs


def evaluate_checkpoint(path: str | Path, eval_episodes: int = 10, seed: int = 0,
                        env_id: str | None = None, noise: float = 0.0, opponent: str | None = None) -> EpisodeStats:
    """Run the checkpoint's deterministic policy for ``eval_episodes`` episodes (one per env copy);
    with ``noise`` > 0, with Gaussian noise of that standard deviation on its actions (:func:`with_noise`);
    on tank battle against ``opponent`` (``bot:easy``, ``bot:hard``, ``pool:DIR``, or a checkpoint file:
    that team drives blue; default the checkpoint's training opponent, of a curriculum its last stage
    without ``pool:self``)."""
    if eval_episodes <= 0:
        raise ValueError(f"eval_episodes must be positive, got {eval_episodes}")
    checkpoint = load_checkpoint(path)
    policy = checkpoint.policy()
    if noise:
        policy = with_noise(policy, noise, np.random.default_rng(seed))
    if opponent is None and checkpoint.args.get("opponent"):
        from cleanrl_marl.opponents import last_stage  # tank ids only: tank is there

        opponent = last_stage(checkpoint.args["opponent"])
    if opponent is not None and opponent.endswith(".cleanrl_model"):  # one frozen team: a pool of one
        if not Path(opponent).is_file():
            raise FileNotFoundError(f"--opponent {opponent}: no checkpoint there")
        opponent = f"pool:{opponent}"
    envs = make_eval_env(checkpoint, eval_episodes, env_id, **({"opponent": opponent} if opponent else {}))
    try:
        return rollout(policy, envs, seed=seed)
    finally:
        envs.close()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", help="path of a .cleanrl_model file written by --save-model")
    parser.add_argument("--episodes", type=int, default=10, help="number of evaluation episodes")
    parser.add_argument("--seed", type=int, default=0, help="seed of the evaluation envs")
    parser.add_argument("--noise", type=float, default=0.0,
                        help="standard deviation of Gaussian noise on the actions (0: the deterministic policy)")
    parser.add_argument("--opponent", help="tank battle: who drives blue: bot:easy, bot:hard, pool:DIR or a "
                        "checkpoint file (default: the checkpoint's training opponent)")
    parser.add_argument("--torch-threads", type=int, default=INFERENCE_THREADS,
                        help=f"torch threads of the policy (default {INFERENCE_THREADS}: fast beside a training run)")
    args = parser.parse_args(argv)
    if args.torch_threads < 1:
        parser.error(f"--torch-threads must be at least 1, got {args.torch_threads}")
    torch.set_num_threads(args.torch_threads)
    try:
        episodes = evaluate_checkpoint(args.checkpoint, args.episodes, args.seed, noise=args.noise,
                                       opponent=args.opponent)
    except (FileNotFoundError, ValueError) as error:
        parser.error(str(error))
    returns = episodes.team_return
    print(f"{len(returns)} episodes: mean team return {np.mean(returns):.2f} +- {np.std(returns):.2f} (std)")
    winners = [outcome["winner"] for outcome in episodes.outcomes if outcome is not None]
    if any(winner is not None for winner in winners):  # tank battle: who won each episode
        counts = {name: winners.count(name) for name in sorted({w for w in winners if w is not None})}
        print("outcomes: " + ", ".join(f"{name} {count}" for name, count in counts.items())
              + f" (of {len(winners)} episodes)")


if __name__ == "__main__":
    main()
