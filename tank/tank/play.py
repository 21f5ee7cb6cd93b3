"""The ``python -m tank.play`` command: play or watch the tank game, and record episodes.

Modes: ``pvp`` (two players on one keyboard, red against blue), ``pvb`` (one player
against the bot), ``bvb`` (bot against bot; ``--headless`` runs it without a window).
Any team not on the keyboard may instead be driven by a policy: ``--red-policy
package.module:factory`` on the command line, or ``main(argv, policy_factories={"red":
factory})`` from code. The pieces: tank.episode (the episode loop), tank.window (the
window), tank.lineup (who drives each team), tank.summary (the terminal summary).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

from . import battle_v0, scoring_v0
from .bots import DIFFICULTIES
from .controllers import PolicyFactory, describe, load_policy_factory
from .env import shipped_scenario
from .episode import EpisodeResult, run_episode  # noqa: F401 (run_episode's old home: tank.play)
from .lineup import MODES, build_controllers, keyboard_teams, team_driver
from .recording import save_episode
from .scenario import TEAM_NAMES, ScenarioError, load_scenario
from .summary import episode_summary
from .window import NoDisplayError, PlayWindow, key_legend

TASKS = {"battle": (battle_v0, "battle.xlsx"), "scoring": (scoring_v0, "scoring.xlsx")}
DEFAULT_FPS = 8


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
    add("--difficulty", choices=DIFFICULTIES, default="easy", help="scripted bot level (default easy)")
    add("--human-team", choices=TEAM_NAMES, default="red", help="the player's team in pvb (default red)")
    add("--teammates", choices=("bot", "idle"), default="bot",
        help="who drives a player's unselected tanks (default bot)")
    for team in TEAM_NAMES:
        add(f"--{team}-policy", metavar="MODULE:FACTORY",
            help=f"drive {team} with factory(agent, observation_space, action_space) -> policy")
    add("--fps", type=int, default=DEFAULT_FPS,
        help=f"steps per second in the window (default {DEFAULT_FPS}; 0 = as fast as possible)")
    add("--seed", type=int, default=None, help="seed of the env reset and the bots (default: random)")
    add("--max-steps", type=int, default=None, help="episode length (default: the scenario's rules sheet)")
    add("--tile-size", type=int, default=24, help="pixels per tile (default 24)")
    add("--action-mask", action="store_true",
        help="apply the paper's wall mask to every tank's action (as policies trained with it expect)")
    add("--mirror-blue", action="store_true",
        help="blue's policy sees the map upside down and numbers its tanks from its own side (a team trained "
             "as red on tank_battle plays blue; the keyboard and the bot still steer by the map)")
    add("--record", type=Path, metavar="FILE",
        help="save the episode to FILE (.npz; load with tank.recording.load_episode)")
    add("--record-state", action="store_true", help="also record env.state() at every step")
    add("--headless", "--no-window", action="store_true",
        help="no window (only with --mode bvb: bots and policies), for tests and data collection")
    return parser


def _check_args(parser: argparse.ArgumentParser, args: argparse.Namespace, teams_present: tuple[int, ...],
                policy_teams: set[str]) -> None:
    if args.fps < 0:
        parser.error(f"--fps must be >= 0, got {args.fps}")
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
        if not callable(factory):
            parser.error(f"policy_factories[{team!r}] must be callable, got {type(factory).__name__}")
        name = f"{getattr(factory, '__module__', '?')}:{getattr(factory, '__qualname__', type(factory).__name__)}"
        policies[team] = (factory, name)
    for team in TEAM_NAMES:
        spec = getattr(args, f"{team}_policy")
        if spec:
            try:
                policies[team] = (load_policy_factory(spec), spec)
            except ValueError as error:
                parser.error(str(error))
    return policies


def main(argv: Sequence[str] | None = None, policy_factories: Mapping[str, PolicyFactory] | None = None) -> int:
    """The ``python -m tank.play`` command; returns the exit status.

    ``policy_factories`` (team name -> ``factory(agent, observation_space, action_space) ->
    policy``) drives those teams from code, as ``--red-policy`` / ``--blue-policy`` do from
    the command line: e.g. ``main(["--mode", "bvb", "--headless"], policy_factories={"red": f})``.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    policies = _policies(parser, args, policy_factories or {})
    module, default_file = TASKS[args.task]
    scenario_path = args.scenario if args.scenario is not None else shipped_scenario(default_file)
    try:
        scenario = load_scenario(scenario_path)
    except ScenarioError as error:
        parser.error(str(error))
    teams_present = tuple(t for t in (0, 1) if scenario.spawns[t])
    _check_args(parser, args, teams_present, set(policies))
    env = module.parallel_env(
        scenario=scenario,
        controlled_teams=tuple(TEAM_NAMES[t] for t in teams_present),
        bot_difficulty=args.difficulty,
        max_cycles=args.max_steps,
        apply_action_mask=args.action_mask,
        mirror_blue=args.mirror_blue,
    )
    try:
        controllers, humans = build_controllers(env, mode=args.mode, human_team=args.human_team,
                                                difficulty=args.difficulty, teammates=args.teammates,
                                                seed=args.seed, policies=policies)
    except ValueError as error:
        parser.error(str(error))
    window = None
    if not args.headless:
        drivers = {TEAM_NAMES[t]: team_driver(controllers, TEAM_NAMES[t]) for t in teams_present}
        window = PlayWindow(humans, key_legend(humans, drivers), args.fps, args.tile_size)
    metadata = {
        "task": args.task,
        "scenario": str(scenario_path),
        "seed": args.seed,
        "mode": args.mode,
        "difficulty": args.difficulty,
        "max_steps": env.game.max_steps,
        "action_mask": args.action_mask,
        "mirror_blue": args.mirror_blue,
        "controllers": {agent: describe(c) for agent, c in controllers.items()},
    }
    try:
        result = run_episode(env, controllers, seed=args.seed, window=window, record=args.record is not None,
                             record_state=args.record_state, metadata=metadata)
    except (NoDisplayError, *_display_errors()) as error:
        hint = "use --headless with --mode bvb, or run where a display is available"
        print(f"error: cannot open a window ({error}); {hint}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted: nothing recorded", file=sys.stderr)
        return 130
    finally:
        if window is not None:
            window.close()
        env.close()
    print(episode_summary(result, teams_present))
    if args.record is not None and result.episode is not None:
        path = save_episode(args.record, result.episode)
        print(f"recorded {result.episode.num_steps} steps of {len(result.episode.agents)} agents to {path}")
    return 0


def _display_errors() -> tuple[type[BaseException], ...]:
    """pygame.error, if pygame is loaded (a missing display raises it)."""
    pygame = sys.modules.get("pygame")
    return (pygame.error,) if pygame is not None else ()


if __name__ == "__main__":
    sys.exit(main())
