"""Roll out a deterministic policy: the scripts' periodic evaluations and GIFs, and a checkpoint's evaluation.

    python -m cleanrl_marl.evaluation runs/simple_spread__matd3__1__1700000000/matd3.cleanrl_model --episodes 20

The algorithm scripts use :class:`Evaluation` for their evaluations and :func:`save_video` for
``--capture-video``; this module's CLI plays a checkpoint (:mod:`cleanrl_marl.checkpoints` owns their
format) in the env it was trained on (:func:`make_eval_env`). No library module imports a script.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch

from cleanrl_marl.checkpoints import Checkpoint, CheckpointError, Policy, load_checkpoint, run_env_options
from cleanrl_marl.envs import EpisodeStats, VecEnv, env_spec, make_env, tank_task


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


def outcome_counts(outcomes: Sequence[Any]) -> dict[str, int] | None:
    """How many episodes red ``won``, ``drawn`` and ``lost`` (and left ``undecided``: none has won when red's
    last tank is gone before the game is decided), from the tank battle outcomes of :class:`EpisodeStats`;
    None where the env reports no winner (scoring, MPE)."""
    winners = [None if outcome is None else outcome.get("winner") for outcome in outcomes]
    if not any(winner is not None for winner in winners):
        return None
    return {"won": winners.count("red"), "drawn": winners.count("draw"), "lost": winners.count("blue"),
            "undecided": winners.count(None)}


def outcome_rates(outcomes: Sequence[Any]) -> dict[str, float] | None:
    """The shares of episodes that red won, drew and lost (``win_rate``, ``draw_rate``, ``loss_rate``), from
    the tank battle outcomes of :class:`EpisodeStats`; None where the env reports no winner (scoring, MPE)."""
    counts = outcome_counts(outcomes)
    if counts is None:
        return None
    n = len(outcomes)
    return {"win_rate": counts["won"] / n, "draw_rate": counts["drawn"] / n, "loss_rate": counts["lost"] / n}


def outcomes_text(outcomes: Sequence[Any]) -> str | None:
    """``won 7 / drawn 2 / lost 1`` (``/ undecided 1`` where any was) of :func:`outcome_counts`; None without winners."""
    counts = outcome_counts(outcomes)
    if counts is None:
        return None
    return " / ".join(f"{key} {n}" for key, n in counts.items() if n or key != "undecided")


def evaluation_line(global_step: int, stats: EpisodeStats, played: dict[str | None, EpisodeStats]) -> str:
    """The terminal line of an evaluation, as CleanRL prints its episodes: ``global_step=5000,
    eval/episodic_return=-1.23`` and, against each opponent ``played`` (training opponent first), ``vs bot:easy
    won 7 / drawn 2 / lost 1``."""
    parts = [f"global_step={global_step}", f"eval/episodic_return={stats.team_return.mean():.2f}"]
    parts += [f"vs {opponent} {text}" for opponent, opponent_stats in played.items()
              if (text := outcomes_text(opponent_stats.outcomes)) is not None]
    return ", ".join(parts)


class Evaluation:
    """The scripts' periodic evaluation of the deterministic policy, logged to TensorBoard and printed as one
    terminal line (:func:`evaluation_line`).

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
            from cleanrl_marl.opponents import BOT_OPPONENTS, default_opponent, parse_schedule  # tank ids only

            opponent = env_options.get("opponent")
            schedule = parse_schedule(default_opponent(tank_task(env_id)) if opponent is None else opponent)
            self.stages, self.bots = [(stage.start, str(stage)) for stage in schedule], BOT_OPPONENTS
        self.envs: dict[str | None, VecEnv] = {}  # by opponent

    def _envs(self, opponent: str | None) -> VecEnv:
        if opponent not in self.envs:
            options = self.env_options if opponent is None else {**self.env_options, "opponent": opponent}
            self.envs[opponent] = make_env(self.env_id, self.episodes, **options)
        return self.envs[opponent]

    def __call__(self, policy: Policy, writer: Any, global_step: int, label: str = "") -> EpisodeStats:
        """Evaluate ``policy``, log it at ``global_step``, and return the training env's statistics; the terminal
        line starts with ``label`` (a many-seed run's seed)."""
        opponent = [opponent for start, opponent in self.stages if start <= global_step][-1]
        stats = rollout(policy, self._envs(opponent), seed=self.seed)
        writer.add_scalar("eval/episodic_return", stats.team_return.mean(), global_step)
        self._log_outcomes(writer, "eval", stats, global_step)
        played = {opponent: stats}
        for bot in self.bots:
            bot_stats = stats if bot == opponent else rollout(policy, self._envs(bot), seed=self.seed)
            self._log_outcomes(writer, f"eval/{bot.replace(':', '_')}", bot_stats, global_step)
            played[bot] = bot_stats
        print(label + evaluation_line(global_step, stats, played), flush=True)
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


INFERENCE_THREADS = 1
"""torch threads of the commands that only play a checkpoint (evaluation, play, the benchmark tools): their batches
of a few observations gain little from a second thread, and beside a training run, with the cores busy, threads
that wait for each other are far slower (docs/tank.md#opponents-self-play)."""


def make_eval_env(checkpoint: Checkpoint, num_envs: int, env_id: str | None = None, **env_kwargs: Any) -> VecEnv:
    """Envs like the checkpoint's training envs (:func:`~cleanrl_marl.checkpoints.run_env_options`: reward mode,
    episode length, scenario, action mask), ``env_kwargs`` over them, against the env's own opponent unless
    ``env_kwargs`` names one (a training opponent is a curriculum: :func:`evaluate_checkpoint` chooses).

    A checkpoint that does not fit them (its scenario gone, or changed to other sizes) raises
    :class:`~cleanrl_marl.checkpoints.CheckpointError` before its actors see an observation."""
    options = {**run_env_options(checkpoint.args), "opponent": None, **env_kwargs}
    scenario = options.get("scenario") if "scenario" in env_kwargs else checkpoint.training_scenario()
    env_id = env_id or checkpoint.env_id
    envs = make_env(env_id, num_envs, **options)
    try:
        checkpoint.check_fits(f"the env {env_id}" + (f" of {scenario}" if isinstance(scenario, (str, Path)) else ""),
                              envs.observation_sizes, envs.action_sizes, envs.agents)
    except CheckpointError:
        envs.close()
        raise
    return envs


def evaluate_checkpoint(path: str | Path, eval_episodes: int = 10, seed: int = 0,
                        env_id: str | None = None, noise: float = 0.0, opponent: str | None = None) -> EpisodeStats:
    """Run the checkpoint's deterministic policy for ``eval_episodes`` episodes (one per env copy);
    with ``noise`` > 0, with Gaussian noise of that standard deviation on its actions (:func:`with_noise`);
    on tank battle against ``opponent`` (``bot:easy``, ``bot:hard``, ``pool:DIR``, several comma-separated, or a
    checkpoint file: that team drives blue), by default the checkpoint's training opponent (of a curriculum its
    last stage without ``pool:self``). An evaluation plays one opponent: a curriculum in ``opponent`` is an error."""
    if eval_episodes <= 0:
        raise ValueError(f"eval_episodes must be positive, got {eval_episodes}")
    checkpoint = load_checkpoint(path)
    policy = checkpoint.policy()
    if noise:
        policy = with_noise(policy, noise, np.random.default_rng(seed))
    if opponent is not None:  # an env without an opponent team refuses it in make_env
        one_stage = _one_stage(opponent) if env_spec(env_id or checkpoint.env_id).opponents else opponent
        envs = make_eval_env(checkpoint, eval_episodes, env_id, opponent=one_stage)
    elif checkpoint.args.get("opponent") is not None:
        envs = _against_training_opponent(checkpoint, eval_episodes, env_id)
    else:
        envs = make_eval_env(checkpoint, eval_episodes, env_id)
    try:
        return rollout(policy, envs, seed=seed)
    finally:
        envs.close()


def _one_stage(opponent: str) -> str:
    """A tank battle ``--opponent`` of an evaluation, as make_env reads it: a checkpoint file is a pool of one; a
    curriculum, of which an evaluation would play the first stage only, is refused."""
    from cleanrl_marl.opponents import OpponentError, parse_schedule  # tank battle: tank is there

    if opponent.endswith(".cleanrl_model"):  # one frozen team: a pool of one
        if not Path(opponent).is_file():
            raise FileNotFoundError(f"--opponent {opponent}: no checkpoint there")
        return f"pool:{opponent}"
    stages = parse_schedule(opponent)
    if len(stages) > 1:
        raise OpponentError(opponent, f"a curriculum (stages separated by spaces) is for training; an evaluation "
                                      f"plays one opponent: give one stage, e.g. {str(stages[-1])!r}")
    return opponent


def _against_training_opponent(checkpoint: Checkpoint, num_envs: int, env_id: str | None) -> VecEnv:
    """Envs against the opponent the checkpoint was trained against last (:func:`~cleanrl_marl.opponents.last_stage`;
    none left: the env's own); one that cannot be played is reported as the checkpoint's, not as a flag's."""
    from cleanrl_marl.opponents import OpponentError  # a training opponent: tank battle, tank is there

    try:
        opponent = training_opponent(checkpoint)
        return make_eval_env(checkpoint, num_envs, env_id, **({} if opponent is None else {"opponent": opponent}))
    except OpponentError as error:
        raise CheckpointError(checkpoint.path, f"its training opponent {error.value!r} cannot be played here: "
                                               f"{error.problem}; choose one with --opponent") from None


def training_opponent(checkpoint: Checkpoint) -> str | None:
    """The opponent a checkpoint was trained against last, as an ``--opponent`` value (its curriculum's last stage
    without ``pool:self``, :func:`~cleanrl_marl.opponents.last_stage`); None where it names none (the env's own)."""
    if checkpoint.args.get("opponent") is None:
        return None
    from cleanrl_marl.opponents import last_stage  # a training opponent: tank battle, tank is there

    return last_stage(checkpoint.args["opponent"])


def sides_line(checkpoint_path: str | Path, opponent: str | None, outcomes: Sequence[Any]) -> str | None:
    """``checkpoint (red) vs bot:hard (blue): won 9 / drawn 1 / lost 0``: who played which side of an evaluation
    against ``opponent`` (None: the checkpoint's training opponent, else the env's own bot), and how it went;
    None where the env reports no winner."""
    text = outcomes_text(outcomes)
    if text is None:
        return None
    from cleanrl_marl.opponents import CONTROLLED_TEAM, OPPONENT_TEAM, default_opponent  # tank battle: tank is there

    checkpoint = load_checkpoint(checkpoint_path)
    opponent = opponent or training_opponent(checkpoint) or default_opponent(tank_task(checkpoint.env_id))
    return f"checkpoint ({CONTROLLED_TEAM}) vs {opponent} ({OPPONENT_TEAM}): {text}"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", help="path of a .cleanrl_model file written by --save-model")
    parser.add_argument("--episodes", type=int, default=10, help="number of evaluation episodes")
    parser.add_argument("--seed", type=int, default=0, help="seed of the evaluation envs")
    parser.add_argument("--noise", type=float, default=0.0,
                        help="standard deviation of Gaussian noise on the actions (0: the deterministic policy)")
    parser.add_argument("--opponent", help="tank battle: who drives blue: bot:easy, bot:hard, pool:DIR, several "
                        "comma-separated, or a checkpoint file (default: the checkpoint's training opponent, of a "
                        "curriculum its last stage)")
    parser.add_argument("--torch-threads", type=int, default=INFERENCE_THREADS,
                        help=f"torch threads of the policy (default {INFERENCE_THREADS}: fast beside a training run)")
    args = parser.parse_args(argv)
    if args.torch_threads < 1:
        parser.error(f"--torch-threads must be at least 1, got {args.torch_threads}")
    torch.set_num_threads(args.torch_threads)
    try:
        episodes = evaluate_checkpoint(args.checkpoint, args.episodes, args.seed, noise=args.noise,
                                       opponent=args.opponent)
    except (FileNotFoundError, ValueError) as error:  # a file, or a value, that cannot be played: one line
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)
    returns = episodes.team_return
    print(f"{len(returns)} episodes: mean team return {np.mean(returns):.2f} +- {np.std(returns):.2f} (std)")
    print(f"episode length: median {np.median(episodes.length):g} steps (shortest {np.min(episodes.length):g}, "
          f"longest {np.max(episodes.length):g})")
    sides = sides_line(args.checkpoint, args.opponent, episodes.outcomes)
    if sides is not None:  # tank battle
        print(sides)


if __name__ == "__main__":
    main()
