"""The bookkeeping of a training run that the five algorithm scripts share and that is not their algorithm.

The scripts import it as they import the replay buffer; what they hold themselves is the algorithm
(networks, target, update) and the loop that calls it. Here:

- :func:`check_args`: the clear error for an argument out of its range (``--batch-size must be positive``);
- :func:`torch_device`: the device of ``--cuda``, an error where there is none;
- :class:`Every`: "every N env steps" for the evaluations and checkpoints (0: never);
- :class:`RunLog`: the run's TensorBoard writer (``runs/{run_name}``, CleanRL's keys) and the one-line
  progress summaries on the terminal.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
import torch
from torch.utils.tensorboard import SummaryWriter

from cleanrl_marl.flags import flag_name
from cleanrl_marl.envs import VecEnv
from cleanrl_marl.evaluation import Evaluation, rollout, save_video


# the ranges of the arguments every script has; a script names its algorithm's own
POSITIVE = ("total_timesteps", "num_envs", "num_seeds", "buffer_size", "batch_size", "hidden_dim", "encoder_width",
            "train_frequency", "eval_episodes", "log_interval", "torch_threads", "actor_learning_rate",
            "critic_learning_rate", "max_grad_norm", "max_cycles")
NON_NEGATIVE = ("learning_starts", "eval_interval", "actor_regularization", "checkpoint_interval", "exploration_noise")
UNIT = ("gamma", "tau")


def check_args(args: Any, positive: Iterable[str] = (), non_negative: Iterable[str] = (),
               unit: Iterable[str] = ()) -> None:
    """Raise ``ValueError`` naming the flag (``--batch-size must be positive, got 0``) for the first field of
    ``args`` out of its range (NaN is out of every range; None, an optional flag not given, is in): <= 0 in
    :data:`POSITIVE` or ``positive``, < 0 in :data:`NON_NEGATIVE` or ``non_negative``, outside [0, 1] in
    :data:`UNIT` or ``unit``; and ``--opponent`` against ``--checkpoint-interval``."""
    for name in (*POSITIVE, *positive):
        value = getattr(args, name)
        if value is not None and not value > 0:
            raise ValueError(f"{flag_name(name)} must be positive, got {value}")
    for name in (*NON_NEGATIVE, *non_negative):
        if not getattr(args, name) >= 0:
            raise ValueError(f"{flag_name(name)} must be >= 0, got {getattr(args, name)}")
    for name in (*UNIT, *unit):
        if not 0.0 <= getattr(args, name) <= 1.0:
            raise ValueError(f"{flag_name(name)} must be in [0, 1], got {getattr(args, name)}")
    if getattr(args, "opponent", None) is not None:  # a curriculum's pool:self against --checkpoint-interval
        from cleanrl_marl.opponents import check_schedule  # tank battle only: tank is there

        check_schedule(args.opponent, args.checkpoint_interval, args.num_envs)


def torch_device(cuda: bool) -> torch.device:
    """The CUDA device for ``--cuda`` (an error where torch sees none), else the CPU."""
    if cuda and not torch.cuda.is_available():
        raise SystemExit("error: --cuda: torch sees no CUDA device here (torch.cuda.is_available() is False)")
    return torch.device("cuda" if cuda else "cpu")


class Every:
    """Calling it with the env steps done says whether the next multiple of ``interval`` was reached (once
    per multiple); with ``interval`` 0 it never is."""

    def __init__(self, interval: int) -> None:
        self.interval, self.next_step = interval, interval

    def __call__(self, steps_done: int) -> bool:
        if not self.interval or steps_done < self.next_step:
            return False
        self.next_step += self.interval
        return True


class RunLog:
    """A training run's TensorBoard events in ``runs/{run_name}`` and its progress lines on the terminal.

    Made with the run's ``Args`` (written as the ``hyperparameters`` text) and the env's agent names (the
    per-agent keys). The clock of ``charts/SPS`` starts when it is made. In a run of several seeds each seed
    has its own log, which reads the episodes of its own env ``copies`` (first, stop) and prints its seed.
    """

    def __init__(self, run_name: str, args: Any, agents: Sequence[str], copies: tuple[int, int] | None = None) -> None:
        self.run_name, self.agents, self.copies = run_name, list(agents), copies
        self.prefix = f"seed {args.seed:>3}  " if copies is not None else ""
        self.total_timesteps, self.log_interval = args.total_timesteps, args.log_interval
        self.next_log_step = args.log_interval
        self.writer = SummaryWriter(f"runs/{run_name}")
        self.writer.add_text(
            "hyperparameters",
            "|param|value|\n|-|-|\n%s" % ("\n".join([f"|{key}|{value}|" for key, value in vars(args).items()])),
        )
        self.start_time, self.recent_returns = time.time(), deque(maxlen=100)

    def sps(self, global_step: int) -> int:
        """Env steps per second since the log was made."""
        return int(global_step / (time.time() - self.start_time))

    def episodes(self, infos: Mapping[str, Any], global_step: int) -> None:
        """``charts/episodic_return`` (the team return, docs/envs.md), ``charts/episodic_length`` and
        ``charts/episodic_return/{agent}``: the mean of the episodes that ended at this step (one per env
        copy at most), where any did."""
        if "episodes" not in infos:
            return
        episodes = infos["episodes"] if self.copies is None else infos["episodes"].of_copies(*self.copies)
        if episodes is None:
            return
        self.recent_returns.extend(episodes.team_return)
        self.writer.add_scalar("charts/episodic_return", episodes.team_return.mean(), global_step)
        self.writer.add_scalar("charts/episodic_length", episodes.length.mean(), global_step)
        for j, agent in enumerate(self.agents):
            self.writer.add_scalar(f"charts/episodic_return/{agent}", episodes.agent_returns[:, j].mean(), global_step)

    def losses(self, metrics: Mapping[str, torch.Tensor], global_step: int) -> None:
        """An update's per-agent ``metrics`` (n_agents,) as ``losses/{key}`` (their mean) and
        ``losses/{key}/{agent}``, and ``charts/SPS``."""
        for key, values in metrics.items():
            self.writer.add_scalar(f"losses/{key}", values.mean().item(), global_step)
            for j, agent in enumerate(self.agents):
                self.writer.add_scalar(f"losses/{key}/{agent}", values[j].item(), global_step)
        self.writer.add_scalar("charts/SPS", self.sps(global_step), global_step)

    def evaluation(self, policy: Callable, evaluation: Evaluation, video_env: VecEnv | None,
                   global_step: int, steps_done: int) -> None:
        """``evaluation``'s keys (``eval/episodic_return``: the mean team return of one episode of ``policy``
        in each of its env copies; on tank battle the win, draw and loss rates); with a ``video_env``, one
        episode there from the same seed as ``runs/{run_name}/videos/step_{steps_done}.gif`` and ``eval/video``."""
        evaluation(policy, self.writer, global_step, self.prefix)
        if video_env is not None:
            frames = []
            rollout(policy, video_env, seed=evaluation.seed, on_step=lambda env: frames.append(env.render()))
            save_video(frames, f"runs/{self.run_name}/videos/step_{steps_done}.gif", self.writer, "eval/video",
                       global_step)

    def progress(self, steps_done: int, global_step: int) -> None:
        """Every ``--log-interval`` env steps, one terminal line: steps, SPS, the mean return of the last 100
        episodes."""
        if steps_done < self.next_log_step:
            return
        self.next_log_step += self.log_interval
        recent = np.mean(self.recent_returns) if self.recent_returns else float("nan")
        print(f"{self.prefix}step {steps_done:>9,}/{self.total_timesteps:,}  "
              f"SPS {self.sps(global_step):>6}  return(last 100 ep) {recent:9.2f}", flush=True)

    def close(self) -> None:
        self.writer.close()
