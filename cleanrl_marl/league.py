"""A league: trained teams and scripted bots play each other round-robin and are rated on one scale.

    python -m cleanrl_marl.league bot:easy bot:hard bot:rush bot:defend pretrained:battle --games 20
    python -m cleanrl_marl.league runs/a/matd3.cleanrl_model runs/b/matd3.cleanrl_model bot:hard --task people_battle
    python -m cleanrl_marl.league level:1 level:2 level:3 bot:easy bot:hard bot:rush bot:defend --task people_battle

A player is a checkpoint file of a tank battle team (loaded weights-only,
:func:`cleanrl_marl.checkpoints.load_checkpoint`), a scripted bot (``bot:easy``, ``bot:hard``, ``bot:rush``,
``bot:defend``: ``tank.bots.DIFFICULTIES``), a team that ships with the project (``pretrained:battle``:
``cleanrl_marl.play.PRETRAINED``) or a difficulty level that ships (``level:1`` the weakest, ...:
``cleanrl_marl.play.LEVELS``; a league of them re-measures the ladder). Every pair of players plays ``--games``
games on the task's map, half of them each way round: game k of a pair starts from env seed ``--seed`` + k // 2,
with the first player red in even k and blue in odd k, so both sides of every start state are played. Both
teams are the env's agents (``controlled_teams=("red", "blue")``) with blue's view mirrored (``mirror_blue``, as
on the tank battles): a team trained as red plays blue, and one code path (``tank.episode.run_episode`` with a
controller per tank) plays bots and teams on either side. A checkpoint trained with the paper's action mask gets
it on its own moves (:class:`MaskedMoves`); the other players' moves are not masked.

The games are rated with openskill's Plackett-Luce model, one player a team, a draw a tie (:func:`rate`),
in the order of :func:`schedule` (round k of every pair before round k + 1), so a rerun rates the same
games in the same order and prints the same table. The table (printed, and ``league.md``, ``league.csv``
with the ratings, ``league_games.csv`` with every game) gives each player's rating mu, its uncertainty
sigma and the ordinal mu - 3 sigma (the rating the player is 99.7% sure to exceed, the order of the
table), and wins / draws / losses per pair; ``league.png`` (and ``.svg``) draws the ratings with their
3-sigma bars. Needs the ``league`` extra (``pip install -e ".[league]"``: openskill and matplotlib).
"""

from __future__ import annotations

import argparse
import csv
import importlib
import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from cleanrl_marl.checkpoints import Checkpoint, CheckpointError, load_checkpoint, run_env_options
from cleanrl_marl.cli import fail, one_line_errors
from cleanrl_marl.envs import env_spec, tank_task
from cleanrl_marl.evaluation import INFERENCE_THREADS
from cleanrl_marl.flags import close_match
from cleanrl_marl.opponents import NAMED_BOTS
from cleanrl_marl.play import (
    PRETRAINED, TEAMS, LevelError, checkpoint_policy_factory, level_numbers, level_path, pretrained_path,
)
from tank.bots import DIFFICULTIES
from tank.controllers import (
    BotController, Controller, MapFrameController, PolicyController, describe, tank_index,
)
from tank.episode import run_episode
from tank.game import masked_move
from tank.tasks import TASKS

LEAGUE_TASKS = tuple(name for name, task in TASKS.items() if task.default_opponent is not None)  # two teams
PRETRAINED_PLAYERS = tuple(f"pretrained:{name}" for name in sorted(PRETRAINED))
LEVEL_KIND = "level"  # level:N, a difficulty level that ships
# start states that no training, selection or measure here uses (10,000: the GIFs, 20,000: the measures,
# 30,000: choosing the shipped teams, 40,000 and 50,000: the people's battle, 70,000: the teammates measure)
FIRST_SEED = 60_000
ORDINAL_SIGMAS = 3.0  # the ordinal is mu - 3 sigma: openskill's default
# openskill's ranks: the lower wins, equal ranks tie
RANKS = {"red": [0, 1], "blue": [1, 0], "draw": [0, 0]}


class PlayerError(ValueError):
    """A player name that names no player: ``str()`` reads ``<name>: <what is wrong>``."""

    def __init__(self, name: str, problem: str):
        super().__init__(f"{name}: {problem}")


@dataclass(frozen=True)
class Player:
    """One player of a league: ``name`` as given, and either a bot's kind or a checkpoint."""

    name: str
    bot: str | None = None
    checkpoint: Checkpoint | None = None

    @property
    def masked(self) -> bool:
        """Whether the player's moves go through the paper's action mask (a checkpoint trained with it)."""
        if self.checkpoint is None:
            return False
        options = run_env_options(self.checkpoint.args)
        return env_spec(self.checkpoint.env_id).applies_action_mask(options.get("action_mask"))

    def controllers(self, env: Any, team: str, seed: int) -> dict[str, Controller]:
        """A controller for each tank of ``team`` in ``env`` (a TankEnv of both teams, blue's view mirrored); a
        bot's random numbers from ``seed``."""
        agents = [agent for agent in env.possible_agents if agent.startswith(f"{team}_")]
        mirrored = env.mirror_blue and team == TEAMS[1]
        if self.bot is not None:  # the bot steers by the map: on blue, through the mirror
            bot = BotController(self.bot, seed)
            return dict.fromkeys(agents, MapFrameController(bot) if mirrored else bot)
        factory = checkpoint_policy_factory(self.checkpoint, self.name)
        controllers: dict[str, Controller] = {}
        for agent in agents:
            policy = factory(agent, env.observation_space(agent), env.action_space(agent))
            controller = PolicyController(policy, name=self.name)
            controllers[agent] = MaskedMoves(controller, mirrored) if self.masked else controller
        return controllers


class MaskedMoves:
    """A controller whose moves go through the paper's action mask (``tank.game.masked_move``), as
    ``TankEnv(apply_action_mask=True)`` would apply it to every tank: here to this controller's tanks alone.
    ``mirrored``: the controller sees the map upside down (``mirror_blue``), so its ``move_y`` is turned
    around for the mask, which is the map's."""

    def __init__(self, inner: Controller, mirrored: bool) -> None:
        self.inner, self.mirrored = inner, mirrored
        self.name = describe(inner)

    def act(self, agent: str, observation: np.ndarray, game: Any) -> np.ndarray:
        action = np.array(self.inner.act(agent, observation, game), dtype=np.float32)
        flip = -1.0 if self.mirrored else 1.0
        free = game.free_directions(game.tanks[tank_index(game, agent)])
        move_x, move_y = masked_move(float(action[0]), flip * float(action[1]), free)
        action[0], action[1] = move_x, flip * move_y
        return action


def level_players() -> tuple[str, ...]:
    """The players of the difficulty levels that ship: ``level:1`` (the weakest) ... (none while none ships)."""
    return tuple(f"{LEVEL_KIND}:{number}" for number in level_numbers())


def shipped_players() -> str:
    """The names of the teams that ship, for a help text or an error: ``pretrained:...`` and ``level:1`` ..."""
    levels = level_players()
    shown = levels if len(levels) <= 2 else (levels[0], "...", levels[-1])
    return ", ".join([*PRETRAINED_PLAYERS, *shown])


def parse_player(name: str) -> Player:
    """The player ``name`` names: ``bot:KIND``, ``pretrained:NAME``, ``level:N`` or a checkpoint file; a name that
    is none of them raises :class:`PlayerError`, a file that is no checkpoint :class:`CheckpointError`."""
    kind, colon, value = name.partition(":")
    if colon and kind == "bot":
        if value not in DIFFICULTIES:
            raise PlayerError(name, f"unknown bot{close_match(name, NAMED_BOTS)}; the bots: {', '.join(NAMED_BOTS)}")
        return Player(name, bot=value)
    if colon and kind == "pretrained":
        if value not in PRETRAINED:
            raise PlayerError(name, f"unknown shipped team{close_match(name, PRETRAINED_PLAYERS)}; the project "
                                    f"ships {', '.join(PRETRAINED_PLAYERS)}")
        return Player(name, checkpoint=load_checkpoint(pretrained_path(value)))
    if colon and kind == LEVEL_KIND:
        if not value.isdigit():
            raise PlayerError(name, f"a level is a number: {', '.join(level_players()) or 'none ships yet'}")
        try:
            return Player(name, checkpoint=load_checkpoint(level_path(int(value))))
        except LevelError as error:
            raise PlayerError(name, error.problem) from None
    if not Path(name).exists() and not name.endswith(".cleanrl_model"):  # no file, nor a file's name
        raise PlayerError(name, f"no such file, nor a player's name{_close_player(name)}; a player is a checkpoint "
                                f"file, {', '.join(NAMED_BOTS)} or {shipped_players()}")
    return Player(name, checkpoint=load_checkpoint(name))


def _close_player(name: str) -> str:
    """`` (did you mean bot:hard?)`` for a name close to a player's, given with or without its ``bot:`` or
    ``pretrained:``."""
    named = (*NAMED_BOTS, *PRETRAINED_PLAYERS, *level_players())
    return (close_match(name, named) or close_match(f"bot:{name}", NAMED_BOTS)
            or close_match(f"pretrained:{name}", PRETRAINED_PLAYERS))


def make_league_env(task: str, max_steps: int | None = None) -> Any:
    """The TankEnv of a league on ``task``'s map: both teams agents, blue's view mirrored; ``max_steps``: the
    game's length (None: the map's rules)."""
    module = importlib.import_module(TASKS[task].module)
    return module.parallel_env(controlled_teams=TEAMS, mirror_blue=True, max_cycles=max_steps)


def check_fits(player: Player, env: Any, task: str) -> None:
    """Raise :class:`CheckpointError` unless the checkpoint player is a tank battle team whose actors take this
    env's observations, on either side: before any game is played."""
    checkpoint = player.checkpoint
    if checkpoint is None:
        return
    trained = tank_task(checkpoint.env_id)
    if trained is None or trained.default_opponent is None:
        raise CheckpointError(checkpoint.path, f"trained on {checkpoint.env_id!r}; a league plays tank battle "
                                               f"teams (a task of two teams: {', '.join(LEAGUE_TASKS)})")
    agents = env.possible_agents
    observation_sizes = [env.observation_space(agent).shape[0] for agent in agents]
    action_sizes = [env.action_space(agent).shape[0] for agent in agents]
    for team in TEAMS:
        checkpoint.check_fits_team(f"the {team} team of the {task} map", team, agents, observation_sizes, action_sizes)


@dataclass(frozen=True)
class Fixture:
    """One game to play: who is red, who is blue, and the env seed of its start state."""

    red: str
    blue: str
    seed: int


@dataclass(frozen=True)
class GameResult:
    """One game played: its fixture's players and seed, ``winner`` ("red", "blue" or "draw"), how it ended
    (``reason``: env.outcome()'s) and its length in steps."""

    red: str
    blue: str
    seed: int
    winner: str
    reason: str
    steps: int


def schedule(players: Sequence[str], games: int, first_seed: int = FIRST_SEED) -> list[Fixture]:
    """Every game of a round-robin of ``players``, ``games`` per pair (an even number), in the order they are
    rated: round k of every pair (in the players' order) before round k + 1. In round k the first of a pair is
    red when k is even, blue when odd, from env seed ``first_seed + k // 2``: each start state is played once
    each way round."""
    if games < 2 or games % 2:
        raise ValueError(f"--games: an even number of at least 2 (each pair plays half its games each way "
                         f"round), got {games}")
    pairs = list(itertools.combinations(players, 2))
    return [Fixture(*((a, b) if k % 2 == 0 else (b, a)), first_seed + k // 2) for k in range(games) for a, b in pairs]


def play_game(env: Any, red: Player, blue: Player, seed: int) -> GameResult:
    """One game of ``env`` (:func:`make_league_env`), ``red`` against ``blue``, from env seed ``seed``."""
    controllers = {**red.controllers(env, TEAMS[0], 2 * seed), **blue.controllers(env, TEAMS[1], 2 * seed + 1)}
    result = run_episode(env, controllers, seed=seed)
    return GameResult(red.name, blue.name, seed, result.winner, result.reason, result.steps)


@dataclass(frozen=True)
class Rating:
    """A player's rating: the mean ``mu`` of openskill's belief of its skill, its uncertainty ``sigma``, and
    ``ordinal``, mu - 3 sigma."""

    player: str
    mu: float
    sigma: float
    ordinal: float


def rate(results: Sequence[GameResult], players: Sequence[str]) -> list[Rating]:
    """Every player's rating after ``results``, rated one game after the other in the order given (openskill's
    Plackett-Luce model: each side a team of one player; a draw a tie), from openskill's starting rating;
    best first (by ordinal, then name)."""
    from openskill.models import PlackettLuce

    # tau 0: a player's skill does not drift between games (frozen teams, fixed bots), so no game's
    # uncertainty is added back and sigma only shrinks as games are played
    model = PlackettLuce(tau=0.0)
    ratings = {player: model.rating(name=player) for player in players}
    for game in results:
        if game.red == game.blue:
            raise ValueError(f"game of seed {game.seed}: {game.red} plays itself")
        if game.winner not in RANKS:
            raise ValueError(f"game {game.red} (red) vs {game.blue} (blue), seed {game.seed}: winner "
                             f"{game.winner!r}, not one of {', '.join(RANKS)}")
        [[red], [blue]] = model.rate([[ratings[game.red]], [ratings[game.blue]]], ranks=RANKS[game.winner])
        ratings[game.red], ratings[game.blue] = red, blue
    table = [Rating(player, r.mu, r.sigma, r.ordinal(z=ORDINAL_SIGMAS)) for player, r in ratings.items()]
    return sorted(table, key=lambda rating: (-rating.ordinal, rating.player))


@dataclass(frozen=True)
class Record:
    """Games won, drawn and lost."""

    won: int = 0
    drawn: int = 0
    lost: int = 0

    def __str__(self) -> str:
        return f"{self.won} / {self.drawn} / {self.lost}"


def record(results: Sequence[GameResult], player: str, opponent: str | None = None, side: str | None = None) -> Record:
    """``player``'s games won, drawn and lost in ``results``: against ``opponent`` (None: anyone), as ``side``
    ("red", "blue"; None: either)."""
    counts = {"won": 0, "drawn": 0, "lost": 0}
    for game in results:
        sides = {TEAMS[0]: (game.red, game.blue), TEAMS[1]: (game.blue, game.red)}
        for team, (me, other) in sides.items():
            if me == player and opponent in (None, other) and side in (None, team):
                key = "drawn" if game.winner == "draw" else "won" if game.winner == team else "lost"
                counts[key] += 1
    return Record(**counts)


def league_markdown(ratings: Sequence[Rating], results: Sequence[GameResult], title: str) -> str:
    """The league's table: the ratings, best first, and each pair's games (from the better-rated player's side)."""
    lines = [f"## {title}", "",
             "| rank | player | mu | sigma | mu - 3 sigma | won / drawn / lost |", "|---|---|---|---|---|---|"]
    for rank, rating in enumerate(ratings, 1):
        lines.append(f"| {rank} | {rating.player} | {rating.mu:.2f} | {rating.sigma:.2f} | {rating.ordinal:.2f} | "
                     f"{record(results, rating.player)} |")
    lines += ["", "| player | opponent | won / drawn / lost | as red | as blue | median steps |",
              "|---|---|---|---|---|---|"]
    order = [rating.player for rating in ratings]
    for player, opponent in itertools.combinations(order, 2):
        steps = [game.steps for game in results if {game.red, game.blue} == {player, opponent}]
        lines.append(f"| {player} | {opponent} | {record(results, player, opponent)} | "
                     f"{record(results, player, opponent, TEAMS[0])} | {record(results, player, opponent, TEAMS[1])} | "
                     f"{np.median(steps):.0f} |")
    return "\n".join(lines) + "\n"


def write_csvs(ratings: Sequence[Rating], results: Sequence[GameResult], out: Path) -> list[Path]:
    """``league.csv`` (a row per player, best first) and ``league_games.csv`` (a row per game, in rating order)."""
    players = out / "league.csv"
    with open(players, "w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(["rank", "player", "mu", "sigma", "ordinal", "won", "drawn", "lost"])
        for rank, rating in enumerate(ratings, 1):
            total = record(results, rating.player)
            writer.writerow([rank, rating.player, f"{rating.mu:.4f}", f"{rating.sigma:.4f}", f"{rating.ordinal:.4f}",
                             total.won, total.drawn, total.lost])
    games = out / "league_games.csv"
    with open(games, "w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(["red", "blue", "seed", "winner", "reason", "steps"])
        writer.writerows([game.red, game.blue, game.seed, game.winner, game.reason, game.steps] for game in results)
    return [players, games]


def draw_ratings(ratings: Sequence[Rating], out_stem: Path, title: str) -> list[Path]:
    """The ratings, best at the top: mu with a bar of 3 sigma each side (its left end the ordinal); PNG and SVG."""
    import matplotlib

    matplotlib.use("Agg")  # files only; no display needed
    import matplotlib.pyplot as plt

    figure, ax = plt.subplots(figsize=(6.4, 0.5 * len(ratings) + 1.4))
    rows = np.arange(len(ratings))[::-1]  # the best on top
    ax.errorbar([r.mu for r in ratings], rows, xerr=[ORDINAL_SIGMAS * r.sigma for r in ratings], fmt="o",
                capsize=4, color="tab:blue")
    ax.set_yticks(rows, [r.player for r in ratings])
    ax.set_xlabel("openskill rating: mu, bars 3 sigma each side (the left end: mu - 3 sigma)")
    ax.set_title(title, fontsize="medium", wrap=True)
    ax.grid(axis="x", alpha=0.3)
    figure.tight_layout()
    paths = [out_stem.with_name(out_stem.name + suffix) for suffix in (".png", ".svg")]
    for path in paths:
        figure.savefig(path, dpi=150)
    plt.close(figure)
    return paths


def check_extras() -> None:
    """:func:`fail` unless the ``league`` extra is installed: before any game is played."""
    for module in ("openskill", "matplotlib"):
        try:
            importlib.import_module(module)
        except ImportError:
            fail(f"the league needs {module}: pip install -e \".[league]\"")


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m cleanrl_marl.league", description=__doc__.splitlines()[0])
    parser.add_argument("players", nargs="+", metavar="PLAYER",
                        help=f"a checkpoint file, {', '.join(NAMED_BOTS)} or {shipped_players()}")
    parser.add_argument("--task", choices=LEAGUE_TASKS, default="battle", help="the map (default battle)")
    parser.add_argument("--games", type=int, default=20,
                        help="games per pair, an even number: half each way round (default 20)")
    parser.add_argument("--seed", type=int, default=FIRST_SEED,
                        help=f"env seed of the first start state; game k of a pair starts from seed + k // 2 "
                             f"(default {FIRST_SEED}: start states no training or measure here uses)")
    parser.add_argument("--max-steps", type=int, help="a game's length in steps (default: the map's rules)")
    parser.add_argument("--out", type=Path, default=Path("runs/league"),
                        help="folder of league.md, league.csv, league_games.csv, league.png and .svg "
                             "(default runs/league)")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> None:
    """The ``python -m cleanrl_marl.league`` command."""
    args = parse_args(argv)
    if len(set(args.players)) < len(args.players):
        twice = next(name for name in args.players if args.players.count(name) > 1)
        fail(f"{twice}: given twice; each player plays once")
    if len(args.players) < 2:
        fail(f"a league needs at least two players, got {len(args.players)}")
    if args.max_steps is not None and args.max_steps < 1:
        fail(f"--max-steps: at least 1, got {args.max_steps}")
    with one_line_errors():  # a bad name, or a file that is no checkpoint: one line, before any game
        fixtures = schedule(args.players, args.games, args.seed)
        players = {name: parse_player(name) for name in args.players}
    check_extras()
    torch.set_num_threads(INFERENCE_THREADS)
    env = make_league_env(args.task, args.max_steps)
    with one_line_errors():  # a checkpoint that is no battle team of this map
        for player in players.values():
            check_fits(player, env, args.task)
    rounds = len(fixtures) // args.games
    results = []
    for i, fixture in enumerate(fixtures, 1):
        results.append(play_game(env, players[fixture.red], players[fixture.blue], fixture.seed))
        if i % rounds == 0:
            print(f"played {i // rounds} of {args.games} games per pair", flush=True)
    env.close()
    ratings = rate(results, args.players)
    last_seed = args.seed + args.games // 2 - 1
    seeds = f"seed {args.seed}" if last_seed == args.seed else f"seeds {args.seed}-{last_seed}"
    title = (f"League on {args.task}: {len(players)} players, {args.games} games per pair "
             f"(the start states of {seeds}, each played both ways round)")
    table = league_markdown(ratings, results, title)
    print(table)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "league.md").write_text(table)
    written = [args.out / "league.md", *write_csvs(ratings, results, args.out),
               *draw_ratings(ratings, args.out / "league", title)]
    print("wrote " + ", ".join(map(str, written)))


if __name__ == "__main__":
    main()
