"""The ``python -m tank.play`` command: play or watch the tank game, and record episodes.

Modes: ``pvp`` (two players on one keyboard, red against blue), ``pvb`` (one player
against the bot), ``bvb`` (bot against bot; ``--headless`` runs it without a window).
Any team not on the keyboard may instead be driven by a policy: ``--red-policy
package.module:factory`` on the command line, or ``main(argv, policy_factories={"red":
factory})`` from code. A game is a match of ``--rounds`` rounds (tank.match). The pieces:
tank.episode (the episode loop), tank.window (the window), tank.match (rounds, tally, the
window's phases), tank.lineup (who drives each team), tank.summary (the terminal summary).

A game played or watched in a window is recorded by default, each round its own file, in ``games/``
under the current folder (``$TANK_GAMES_DIR`` names another), named by the date and time it started:
``games/2026-12-24_01-52-07_pvb_round1.npz`` ...; ``--record FILE`` names the file, ``--no-record``
records nothing, and a headless run records only with ``--record``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

from .bots import DEFAULT_DIFFICULTY, DIFFICULTIES
from .controllers import PolicyError, PolicyFactory, check_policy_factory, describe, load_policy_factory
from .env import shipped_scenario
from .episode import run_episode
from .lineup import MODES, TEAMMATE_BOTS, build_controllers, keyboard_teams, team_driver
from .match import Decision, Match, RoundEnd, round_banner
from .recording import RecordingError, RecordTargetError, check_record_target
from .rules import ScenarioError
from .scenario import TEAM_NAMES
from .workbook import load_scenario
from .summary import episode_summary
from .tasks import TASKS
from .window import NoDisplayError, PlayWindow, key_legend

# Steps per second. A person needs about half a second to see a bullet and turn or step aside,
# and a bullet flies 2 tiles a step: at 4 steps/s a shot from 6 tiles leaves that half second
# (docs/tank.md, section "A match", says more). Bots need no reaction time: 8 is for watching.
HUMAN_FPS = 4
WATCH_FPS = 8
# rounds of a match: best of 3 for people; a bots-only run plays one episode unless asked
DEFAULT_ROUNDS = {"pvp": 3, "pvb": 3, "bvb": 1}
# where a game in a window is recorded when no --record names a file (games people play become training data)
GAMES_DIR_VARIABLE, DEFAULT_GAMES_DIR = "TANK_GAMES_DIR", "games"


def help_epilog() -> str:
    from .keyboard import GLOBAL_KEYS_LEGEND, PLAYER_ONE, PLAYER_TWO, SOLO

    def block(title: str, lines: list[str]) -> str:
        return "\n".join([title, *lines])

    return "\n\n".join(
        [
            block(
                "keys, pvp (player 1 is red, player 2 is blue):",
                [f"  player 1 {line.strip()}" for line in PLAYER_ONE.legend()]
                + [f"  player 2 {line.strip()}" for line in PLAYER_TWO.legend()],
            ),
            block("keys, pvb (either hand's keys work):", SOLO.legend()),
            block("always:", GLOBAL_KEYS_LEGEND),
            "A player steers one tank at a time (yellow frame); the team's other tanks follow\n"
            "--teammates. Action per tank: [move_x, move_y, shoot], move_y > 0 is up.\n"
            "Record format and policy hook: docs/tank.md, section 'Playing, keys and the record format'.",
        ]
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m tank.play",
        description="Play or watch the tank game; optionally record the episode.",
        epilog=help_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add = parser.add_argument
    add("--mode", choices=MODES, default="pvb",
        help="pvp: two players, pvb: player vs bot, bvb: bot vs bot (default pvb)")
    add("--task", choices=sorted(TASKS), default="battle",
        help="task whose shipped scenario and name are used (default battle)")
    add("--scenario", type=Path, help="scenario workbook (.xlsx) instead of the task's shipped one")
    add("--difficulty", choices=DIFFICULTIES, default=DEFAULT_DIFFICULTY,
        help=f"scripted bot level (default {DEFAULT_DIFFICULTY})")
    add("--human-team", choices=TEAM_NAMES, default="red", help="the player's team in pvb (default red)")
    add("--teammates", choices=("bot", "idle", *TEAMMATE_BOTS), default="bot",
        help="who drives a player's unselected tanks: bot (of --difficulty), bot:KIND or idle (default bot)")
    for team in TEAM_NAMES:
        add(f"--{team}-policy", metavar="MODULE:FACTORY",
            help=f"drive {team} with factory(agent, observation_space, action_space) -> policy")
    add("--fps", type=int, default=None,
        help=f"steps per second in the window (default {HUMAN_FPS} with players, {WATCH_FPS} for bvb; "
             "0 = as fast as possible)")
    add("--rounds", type=int, default=None,
        help="rounds of the match: it ends when the leader cannot be caught or after N rounds (default "
             + ", ".join(f"{n} for {mode}" for mode, n in DEFAULT_ROUNDS.items())
             + "); with --record each round is its own file, FILE_round1.npz ...")
    add("--seed", type=int, default=None, help="seed of the env reset and the bots (default: random)")
    add("--max-steps", type=int, default=None, help="episode length (default: the scenario's rules sheet)")
    add("--tile-size", type=int, default=24, help="pixels per tile (default 24)")
    add("--action-mask", action="store_true",
        help="apply the paper's wall mask to every tank's action (as policies trained with it expect)")
    add("--mirror-blue", action="store_true",
        help="blue's policy sees the map upside down and numbers its tanks from its own side (a team trained "
             "as red on tank_battle plays blue; the keyboard and the bot still steer by the map)")
    add("--record", metavar="FILE",
        help="save the episode to FILE (.npz; load with tank.recording.load_episode; a match of several "
             "rounds: FILE_round1.npz, ...); checked before the game, and a game that stops early keeps "
             "its steps in FILE.partial.npz; default: a game in a window is recorded (see --no-record)")
    add("--no-record", action="store_true",
        help=f"record nothing (by default a game in a window is recorded in {DEFAULT_GAMES_DIR}/, or "
             f"${GAMES_DIR_VARIABLE}, as DATE_TIME_MODE_roundN.npz)")
    add("--record-state", action="store_true", help="also record env.state() at every step")
    add("--headless", "--no-window", action="store_true",
        help="no window (only with --mode bvb: bots and policies), for tests and data collection")
    return parser


def _check_args(parser: argparse.ArgumentParser, args: argparse.Namespace, teams_present: tuple[int, ...],
                policy_teams: set[str]) -> None:
    if args.fps is not None and args.fps < 0:
        parser.error(f"--fps must be >= 0, got {args.fps}")
    if args.rounds is not None and args.rounds < 1:
        parser.error(f"--rounds must be >= 1, got {args.rounds}")
    if args.max_steps is not None and args.max_steps < 1:
        parser.error(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.tile_size < 8:
        parser.error(f"--tile-size must be >= 8 pixels, got {args.tile_size}")
    if args.headless and args.mode != "bvb":
        parser.error(f"--headless needs --mode bvb: a player needs the window (got --mode {args.mode})")
    present = {TEAM_NAMES[t] for t in teams_present}
    if args.mode == "pvp" and present != set(TEAM_NAMES):
        parser.error(f"--mode pvp needs tanks on both teams; this scenario has only {sorted(present)}")
    if args.mode == "pvb" and args.human_team not in present:
        parser.error(f"--human-team {args.human_team}: this scenario has no {args.human_team} tanks")
    for team in sorted(policy_teams):
        given = f"--{team}-policy" if getattr(args, f"{team}_policy") else f"policy_factories[{team!r}]"
        if team in keyboard_teams(args.mode, args.human_team):
            parser.error(f"{given}: the {team} team is played from the keyboard in --mode {args.mode}")
        if team not in present:
            parser.error(f"{given}: this scenario has no {team} tanks")


def _policies(parser: argparse.ArgumentParser, args: argparse.Namespace,
              policy_factories: Mapping[str, PolicyFactory]) -> dict[str, tuple[PolicyFactory, str]]:
    """team -> (factory, name for records) from ``--{team}-policy`` and from ``policy_factories``."""
    policies = {}
    for team, factory in policy_factories.items():
        if team not in TEAM_NAMES:
            parser.error(f"policy_factories: unknown team {team!r} (teams are {TEAM_NAMES})")
        if getattr(args, f"{team}_policy"):
            parser.error(f"--{team}-policy: the {team} team already has a policy factory given in code")
        try:
            check_policy_factory(factory, f"policy_factories[{team!r}]")
        except PolicyError as error:
            parser.error(str(error))
        policies[team] = (factory, factory_name(factory))
    for team in TEAM_NAMES:
        spec = getattr(args, f"{team}_policy")
        if spec:
            try:
                policies[team] = (load_policy_factory(spec), spec)
            except ValueError as error:
                parser.error(str(error))
    return policies


def factory_name(factory: PolicyFactory) -> str:
    """What records and the legend call a policy factory: "module:qualname"."""
    return f"{getattr(factory, '__module__', '?')}:{getattr(factory, '__qualname__', type(factory).__name__)}"


def main(argv: Sequence[str] | None = None, policy_factories: Mapping[str, PolicyFactory] | None = None,
         teammates_factory: PolicyFactory | None = None) -> int:
    """The ``python -m tank.play`` command; returns the exit status.

    ``policy_factories`` (team name -> ``factory(agent, observation_space, action_space) ->
    policy``) drives those teams from code, as ``--red-policy`` / ``--blue-policy`` do from
    the command line: e.g. ``main(["--mode", "bvb", "--headless"], policy_factories={"red": f})``.
    ``teammates_factory`` drives the keyboard players' unselected tanks instead of ``--teammates``.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    policies = _policies(parser, args, policy_factories or {})
    teammate_policy = None
    if teammates_factory is not None:
        try:
            check_policy_factory(teammates_factory, "teammates_factory")
        except PolicyError as error:
            parser.error(str(error))
        teammate_policy = (teammates_factory, factory_name(teammates_factory))
    task = TASKS[args.task]
    scenario_path = args.scenario if args.scenario is not None else shipped_scenario(task.scenario)
    try:
        scenario = load_scenario(scenario_path)
    except ScenarioError as error:
        parser.error(str(error))
    teams_present = tuple(t for t in (0, 1) if scenario.spawns[t])
    _check_args(parser, args, teams_present, set(policies))
    record_to = record_target(parser, args)  # after the checks: a bad command leaves no games/ folder behind
    rounds = args.rounds if args.rounds is not None else DEFAULT_ROUNDS[args.mode]
    fps = args.fps if args.fps is not None else (WATCH_FPS if args.mode == "bvb" else HUMAN_FPS)
    if record_to is not None:  # every round's file of the match, before anything is played
        for number in range(1, rounds + 1):
            checked_record_target(parser, str(round_record_path(record_to, number, rounds)))
    env = importlib.import_module(task.module).parallel_env(
        scenario=scenario,
        controlled_teams=tuple(TEAM_NAMES[t] for t in teams_present),
        bot_difficulty=args.difficulty,
        max_cycles=args.max_steps,
        apply_action_mask=args.action_mask,
        mirror_blue=args.mirror_blue,
    )

    def lineup(seed: int | None) -> tuple[dict[str, Any], list[Any]]:
        return build_controllers(env, mode=args.mode, human_team=args.human_team, difficulty=args.difficulty,
                                 teammates=args.teammates, seed=seed, policies=policies,
                                 teammate_policy=teammate_policy)

    try:
        controllers, humans = lineup(args.seed)
    except ValueError as error:
        parser.error(str(error))
    window = None
    if not args.headless:
        drivers = {TEAM_NAMES[t]: team_driver(controllers, TEAM_NAMES[t]) for t in teams_present}
        window = PlayWindow(humans, key_legend(humans, drivers), fps, args.tile_size)
    metadata = {
        "task": args.task,
        "scenario": str(scenario_path),
        "mode": args.mode,
        "difficulty": args.difficulty,
        "max_steps": env.game.max_steps,
        "action_mask": args.action_mask,
        "mirror_blue": args.mirror_blue,
        "controllers": {agent: describe(c) for agent, c in controllers.items()},
    }
    try:
        problems = _play_match(args, env, lineup, (controllers, humans), window, rounds, record_to, metadata,
                               teams_present)
    except (NoDisplayError, *_display_errors()) as error:
        hint = "use --headless with --mode bvb, or run where a display is available"
        print(f"error: cannot open a window ({error}); {hint}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as error:
        print(f"interrupted: {_notes(error) or 'nothing recorded'}", file=sys.stderr)
        return 130
    except (RecordingError, RecordTargetError, PolicyError) as error:  # a record refused, a policy's bad output
        print(f"error: {error}" + (f"; {_notes(error)}" if _notes(error) else ""), file=sys.stderr)
        return 1
    except Exception as error:  # a bug in a policy or a controller: its traceback, which shows the notes from 3.11
        if sys.version_info < (3, 11) and _notes(error):
            print(_notes(error), file=sys.stderr)
        raise
    finally:
        if window is not None:
            window.close()
        env.close()
    for problem in problems:
        print(f"error: {problem}", file=sys.stderr)
    return 1 if problems else 0


def _play_match(args: argparse.Namespace, env: Any, lineup: Callable[[int | None], Any], first_lineup: Any,
                window: PlayWindow | None, rounds: int, record_to: Path | None, metadata: dict[str, Any],
                teams_present: tuple[int, ...]) -> list[str]:
    """Play the rounds of a match (again from its start on R) until it is over or the player quits,
    printing each round's summary and the match's; return the problems of records kept elsewhere.
    ``lineup(seed)`` builds the controllers and keyboard players of a round, ``first_lineup`` those
    of the first, built already."""
    match = Match(rounds, [TEAM_NAMES[t] for t in teams_present])
    problems: list[str] = []
    matches = 1
    controllers, humans = first_lineup
    while True:
        number = match.current_round
        seed = None if args.seed is None else args.seed + number - 1  # each round its own start, replayable
        if number > 1 or matches > 1:
            controllers, humans = lineup(seed)
        if window is not None:
            window.start_round(humans, match.status(), match.goal())
        target = None if record_to is None else round_record_path(record_to, number, rounds, matches)
        result = run_episode(env, controllers, seed=seed, window=window, record_state=args.record_state,
                             metadata={**metadata, "seed": seed, "round": number, "rounds": rounds, "match": matches},
                             record_to=target)
        end = RoundEnd.of(env.outcome(), env.game) if result.completed else None
        if end is not None:
            match.add(end)
        print(episode_summary(result, teams_present, end.how if end else "",
                              None if rounds == 1 else f"round {number} of {rounds}"))
        if result.saved is not None and result.episode is not None:
            print(f"recorded {result.episode.num_steps} steps of {len(result.episode.agents)} agents to "
                  f"{result.saved.path}")
            if result.saved.problem is not None:
                problems.append(result.saved.problem)
        if end is None:  # stopped by the player: ESC, the window closed, or R
            decision = window.decision if window is not None else Decision.QUIT
        elif window is not None:
            decision = window.show_round_end(env.game, round_banner(end, match), final=match.over,
                                             status=match.status())
        else:
            decision = Decision.QUIT if match.over else Decision.NEXT
        if decision is Decision.RESTART:
            print(f"match: {match.result()}; R: a new match")
            match, matches = Match(rounds, match.teams), matches + 1
            window.new_match()
        elif decision is Decision.QUIT or match.over:
            break
    if rounds > 1:
        print(f"match: {match.result()}")
    return problems


def round_record_path(target: Path, number: int, rounds: int, match: int = 1) -> Path:
    """Where round ``number`` of match ``match`` is recorded when ``--record`` names ``target``:
    ``target`` itself for a one-round match, else ``game_round2.npz`` beside it; the matches
    begun again with R go to ``game_match2_round1.npz`` (``game_match2.npz`` for one round),
    so that no record is written over."""
    parts = ([f"match{match}"] if match > 1 else []) + ([f"round{number}"] if rounds > 1 else [])
    return target.with_name("_".join([target.stem, *parts]) + target.suffix) if parts else target


def checked_record_target(parser: argparse.ArgumentParser, record: str | None, record_state: bool = False
                          ) -> Path | None:
    """The ``--record`` target as a Path (None without one), checked before anything is played
    (tank.recording.check_record_target); else ``parser.error`` (exit 2) naming the flag, the
    path and why. Also for tools that pass ``--record`` on to this one (cleanrl_marl.play)."""
    if record is None:
        if record_state:
            parser.error("--record-state needs --record FILE")
        return None
    try:
        return check_record_target(record)
    except RecordTargetError as error:
        parser.error(f"--record {error}")


def default_record_path(parser: argparse.ArgumentParser, options: argparse.Namespace) -> Path | None:
    """Where a game is recorded when ``--record`` names no file: for a game in a window (not ``--headless``)
    without ``--no-record``, a new name in the games folder (made if missing), the date and time and the mode
    (``2026-12-24_01-52-07_pvb.npz``, ``..._2.npz`` if a game of the same second has a file); else None."""
    if options.no_record or options.headless:
        return None
    folder = Path(os.environ.get(GAMES_DIR_VARIABLE) or DEFAULT_GAMES_DIR)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        parser.error(f"cannot make the games folder {folder} ({error.strerror or error}); "
                     "name a file with --record FILE, or --no-record")
    rounds = options.rounds if options.rounds is not None else DEFAULT_ROUNDS[options.mode]
    stem = f"{datetime.now():%Y-%m-%d_%H-%M-%S}_{options.mode}"
    path, copy = folder / f"{stem}.npz", 1
    while any(round_record_path(path, n, rounds).exists() for n in range(1, rounds + 1)):
        copy += 1  # never over a record kept already
        path = folder / f"{stem}_{copy}.npz"
    return path


def record_target(parser: argparse.ArgumentParser, options: argparse.Namespace) -> Path | None:
    """The file this game is recorded to (``--record``, else :func:`default_record_path`), checked as
    :func:`checked_record_target` checks it; None when nothing is recorded."""
    if options.no_record and options.record is not None:
        parser.error("--no-record and --record FILE: choose one")
    record = options.record if options.record is not None else default_record_path(parser, options)
    return checked_record_target(parser, None if record is None else str(record), options.record_state)


def check_record_option(parser: argparse.ArgumentParser, argv: Sequence[str]) -> None:
    """Check the ``--record FILE`` among ``argv``, options for this tool, as `main` will, before a
    tool that passes them on does its own slow setup; ``parser.error`` (that tool's) if it fails."""
    options, _ = build_parser().parse_known_args(argv)
    record_target(parser, options)


def _notes(error: BaseException) -> str:
    """The notes added to ``error`` (run_episode says there where the steps played were kept)."""
    return "; ".join(getattr(error, "__notes__", ()))


def _display_errors() -> tuple[type[BaseException], ...]:
    """pygame.error, if pygame is loaded (a missing display raises it)."""
    pygame = sys.modules.get("pygame")
    return (pygame.error,) if pygame is not None else ()


if __name__ == "__main__":
    sys.exit(main())
