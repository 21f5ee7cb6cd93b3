"""Play or watch the tank game, and record episodes: ``python -m tank.play --help``.

Modes: ``pvp`` (two players on one keyboard, red against blue), ``pvb`` (one player
against the bot), ``bvb`` (bot against bot; ``--headless`` runs it without a window).
Any team may instead be driven by a policy: ``--red-policy package.module:factory``
(see tank.controllers). `run_episode` is the loop behind the tool, for scripts that
collect data: it takes ``controllers: dict[agent, Controller]``.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from . import battle_v0, scoring_v0
from .bots import DIFFICULTIES
from .controllers import BotController, Controller, IdleController, PolicyController, describe, load_policy_factory
from .env import TankEnv, shipped_scenario
from .recording import Episode, EpisodeRecorder, save_episode
from .scenario import TEAM_NAMES, ScenarioError, load_scenario

if TYPE_CHECKING:  # the keyboard module loads pygame: only the window needs it
    from .keyboard import HumanPlayer

TASKS = {"battle": (battle_v0, "battle.xlsx"), "scoring": (scoring_v0, "scoring.xlsx")}
MODES = ("pvp", "pvb", "bvb")
DEFAULT_FPS = 8


@dataclass
class EpisodeResult:
    """What `run_episode` returns."""

    steps: int
    returns: dict[str, float]  # each agent's summed reward
    team_scores: tuple[float, float]  # game.scores: red, blue
    winner: str | None  # "red", "blue", "draw", or None (no decision: scoring, or quit early)
    completed: bool  # False when the player quit before the episode ended
    episode: Episode | None  # the record, when run_episode(record=True)


def _winner_name(game: Any) -> str | None:
    if game.winner is None:
        return None
    return "draw" if game.winner == -1 else TEAM_NAMES[game.winner]


def run_episode(
    env: TankEnv,
    controllers: Mapping[str, Controller],
    *,
    seed: int | None = None,
    window: PlayWindow | None = None,
    record: bool = False,
    record_state: bool = False,
    metadata: Mapping[str, Any] | None = None,
) -> EpisodeResult:
    """Play one episode of ``env``, each agent driven by ``controllers[agent]``.

    ``controllers`` must cover ``env.possible_agents``: keyboard players, bots, or any
    policy (`PolicyController`). With ``window`` the episode is drawn and the player may
    pause or quit; without it, it runs as fast as it can. With ``record`` the returned
    result carries the whole episode (``record_state`` adds ``env.state()``), with
    ``metadata`` stored alongside.
    """
    missing = [agent for agent in env.possible_agents if agent not in controllers]
    if missing:
        raise ValueError(f"run_episode: no controller for agents {missing}")
    observations, _ = env.reset(seed=seed)
    game = env.game
    recorder = None
    if record:
        teams = {tank.agent: TEAM_NAMES[tank.team] for tank in game.tanks}
        recorder = EpisodeRecorder(env.possible_agents, [teams[a] for a in env.possible_agents], metadata)
        recorder.reset(observations, state=env.state() if record_state else None)
    returns = dict.fromkeys(env.possible_agents, 0.0)
    completed = True
    while env.agents:
        if window is not None:
            window.before_step(game)
            if window.quit:
                completed = False
                break
        actions = {agent: controllers[agent].act(agent, observations[agent], game) for agent in env.agents}
        observations, rewards, terminations, truncations, _ = env.step(actions)
        for agent, reward in rewards.items():
            returns[agent] += reward
        if recorder is not None:
            state = env.state() if record_state else None
            recorder.step(actions, observations, rewards, terminations, truncations, state=state)
        if window is not None:
            window.draw(game)
    winner = _winner_name(game)
    episode = None
    if recorder is not None:
        recorder.metadata.update(
            steps=recorder.num_steps, completed=completed, winner=winner, team_scores=list(game.scores)
        )
        episode = recorder.episode()
    if window is not None and completed and window.visible:  # nobody could see an invisible window's message
        window.wait_for_key(game, _outcome_message(game, winner))
    return EpisodeResult(game.step_count, returns, (game.scores[0], game.scores[1]), winner, completed, episode)


def _outcome_message(game: Any, winner: str | None) -> str:
    if winner == "draw":
        return "DRAW - press a key" if game.over else "TIME UP: DRAW - press a key"
    if winner is not None:
        return f"{winner.upper()} WINS - press a key"
    return "TIME UP - press a key"


# ---------------------------------------------------------------------- the window
class NoDisplayError(RuntimeError):
    """SDL found no screen to open the play window on."""


INVISIBLE_DRIVERS = ("dummy", "offscreen")
WAIT_FPS = 30  # frame rate while paused or waiting for a key: keeps the window alive without a busy loop


def _driver_chosen_by_user() -> bool:
    return "SDL_VIDEODRIVER" in os.environ


class PlayWindow:
    """The play window: draws each step at ``fps`` and passes the keyboard to the players.

    P pauses, ESC or closing the window quits (``quit`` becomes True). Without a screen
    SDL silently falls back to an invisible window; that raises NoDisplayError unless the
    user chose such a driver (``SDL_VIDEODRIVER=dummy``), as the tests do.
    """

    def __init__(self, humans: Sequence[HumanPlayer], legend: Sequence[Any], fps: int, tile_size: int) -> None:
        from .rendering import Renderer, import_pygame

        self.humans = list(humans)
        self.fps = fps
        self.renderer = Renderer(tile_size, legend=legend)
        self.quit = False
        self.paused = False
        self._opened = False
        self.visible = True
        self._pygame = import_pygame()

    def _events(self, game: Any) -> list[Any]:
        pygame = self._pygame
        events = []
        for event in pygame.event.get():
            if event.type == pygame.QUIT or (event.type == pygame.KEYDOWN and event.key == pygame.K_ESCAPE):
                self.quit = True
            elif event.type == pygame.KEYDOWN and event.key == pygame.K_p:
                self.paused = not self.paused
            elif event.type == pygame.KEYDOWN:
                for human in self.humans:
                    human.key_down(event.key, game)
            elif event.type == pygame.KEYUP:
                for human in self.humans:
                    human.key_up(event.key)
            elif event.type == pygame.WINDOWFOCUSLOST:
                for human in self.humans:
                    human.release_all()
            events.append(event)
        return events

    def before_step(self, game: Any) -> None:
        """Read the keyboard for the coming step; while paused, wait here."""
        for human in self.humans:
            human.new_frame(game)
        if not self._opened:
            self._open(game)
        self._events(game)
        while self.paused and not self.quit:
            self.draw(game, "PAUSED - P to resume", fps=WAIT_FPS)
            self._events(game)

    def _open(self, game: Any) -> None:
        self.draw(game)
        self._opened = True
        driver = self._pygame.display.get_driver()
        self.visible = driver not in INVISIBLE_DRIVERS
        if not self.visible and not _driver_chosen_by_user():
            raise NoDisplayError(f"SDL found no screen and fell back to its {driver!r} driver")

    def draw(self, game: Any, message: str | None = None, fps: int | None = None) -> None:
        """Show the game (and ``message``), waiting to keep to ``fps`` (default: the window's)."""
        selected = {human.selected for human in self.humans}
        self.renderer.show(game, self.fps if fps is None else fps, selected=selected, message=message,
                           handle_events=False)

    def wait_for_key(self, game: Any, message: str) -> None:
        """Show ``message`` until a key is pressed or the window is closed."""
        pygame = self._pygame
        while not self.quit:
            self.draw(game, message, fps=WAIT_FPS)
            if any(event.type == pygame.KEYDOWN for event in self._events(game)):
                return

    def close(self) -> None:
        self.renderer.close()


# ---------------------------------------------------------------------- command line
def key_legend(humans: Sequence[HumanPlayer], drivers: Mapping[str, str] | None = None) -> list[Any]:
    """Legend lines for the window's side panel; ``drivers``: team name -> who drives it."""
    from .keyboard import GLOBAL_KEYS_LEGEND
    from .rendering import SELECTED, TEAM_LIGHT

    lines: list[Any] = []
    for team, driver in (drivers or {}).items():
        lines.append((f"{team.upper()}: {driver}", TEAM_LIGHT[TEAM_NAMES.index(team)]))
    if lines:
        lines.append("")
    for human in humans:
        lines.append((f"{human.scheme.name.upper()}: {TEAM_NAMES[human.team].upper()}", TEAM_LIGHT[human.team]))
        lines.extend(human.scheme.legend())
        lines.append("")
    lines.extend(GLOBAL_KEYS_LEGEND)
    if humans:
        lines += ["", ("Yellow frame: your tank", SELECTED), f"Your other tanks: {humans[0].teammates.name}"]
    return lines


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
    add("--record", type=Path, metavar="FILE",
        help="save the episode to FILE (.npz; load with tank.recording.load_episode)")
    add("--record-state", action="store_true", help="also record env.state() at every step")
    add("--headless", "--no-window", action="store_true",
        help="no window (only with --mode bvb: bots and policies), for tests and data collection")
    return parser


def _check_args(parser: argparse.ArgumentParser, args: argparse.Namespace, teams_present: tuple[int, ...]) -> None:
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
    for team in TEAM_NAMES:
        spec = getattr(args, f"{team}_policy")
        if spec and team in _human_teams(args):
            parser.error(f"--{team}-policy: the {team} team is played from the keyboard in --mode {args.mode}")
        if spec and team not in present:
            parser.error(f"--{team}-policy: this scenario has no {team} tanks")


def _human_teams(args: argparse.Namespace) -> list[str]:
    return {"pvp": list(TEAM_NAMES), "pvb": [args.human_team], "bvb": []}[args.mode]


def build_controllers(env: TankEnv, args: argparse.Namespace) -> tuple[dict[str, Controller], list[HumanPlayer]]:
    """One controller per agent from the command line: keyboard, policy or bot."""
    from .keyboard import PLAYER_ONE, PLAYER_TWO, SOLO, HumanPlayer

    controllers: dict[str, Controller] = {}
    humans: list[HumanPlayer] = []
    human_teams = _human_teams(args)
    for team_id in env.game.teams_present:
        team = TEAM_NAMES[team_id]
        agents = [a for a in env.possible_agents if a.startswith(f"{team}_")]
        bot_seed = None if args.seed is None else args.seed * 2 + 1 + team_id
        spec = getattr(args, f"{team}_policy")
        if team in human_teams:
            scheme = SOLO if args.mode == "pvb" else (PLAYER_ONE, PLAYER_TWO)[team_id]
            teammates = BotController(args.difficulty, bot_seed) if args.teammates == "bot" else IdleController()
            human = HumanPlayer(scheme, team_id, agents, teammates)
            humans.append(human)
            controllers.update(dict.fromkeys(agents, human))
        elif spec:
            factory = load_policy_factory(spec)
            for agent in agents:
                policy = factory(agent, env.observation_space(agent), env.action_space(agent))
                controllers[agent] = PolicyController(policy, name=f"policy:{spec}")
        else:
            controllers.update(dict.fromkeys(agents, BotController(args.difficulty, bot_seed)))
    return controllers, humans


def _driver_name(controllers: Mapping[str, Controller], team: str) -> str:
    """How a team is driven, for the legend: "keyboard:player 1", "bot:easy", "policy:..."."""
    names = {describe(c) for a, c in controllers.items() if a.startswith(f"{team}_")}
    return ", ".join(sorted(names))


def _print_summary(result: EpisodeResult, teams_present: tuple[int, ...]) -> None:
    outcome = {None: "no winner", "draw": "a draw"}.get(result.winner, f"{str(result.winner).upper()} wins")
    print(f"{'episode' if result.completed else 'quit after'} {result.steps} steps: {outcome}")
    for team_id in teams_present:
        team = TEAM_NAMES[team_id]
        per_agent = ", ".join(f"{a} {r:.2f}" for a, r in result.returns.items() if a.startswith(f"{team}_"))
        print(f"  {team}: score {result.team_scores[team_id]:.2f} ({per_agent})")


def main(argv: Sequence[str] | None = None) -> int:
    """The ``python -m tank.play`` command; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    module, default_file = TASKS[args.task]
    scenario_path = args.scenario if args.scenario is not None else shipped_scenario(default_file)
    try:
        scenario = load_scenario(scenario_path)
    except ScenarioError as error:
        parser.error(str(error))
    teams_present = tuple(t for t in (0, 1) if scenario.spawns[t])
    _check_args(parser, args, teams_present)
    env = module.parallel_env(
        scenario=scenario,
        controlled_teams=tuple(TEAM_NAMES[t] for t in teams_present),
        bot_difficulty=args.difficulty,
        max_cycles=args.max_steps,
    )
    try:
        controllers, humans = build_controllers(env, args)
    except ValueError as error:
        parser.error(str(error))
    window = None
    if not args.headless:
        drivers = {TEAM_NAMES[t]: _driver_name(controllers, TEAM_NAMES[t]) for t in teams_present}
        window = PlayWindow(humans, key_legend(humans, drivers), args.fps, args.tile_size)
    metadata = {
        "task": args.task,
        "scenario": str(scenario_path),
        "seed": args.seed,
        "mode": args.mode,
        "difficulty": args.difficulty,
        "max_steps": env.game.max_steps,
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
    _print_summary(result, teams_present)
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
