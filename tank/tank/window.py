"""The play window: draws the game each step, reads the keyboard for the players, and runs the
phases of a match (the start screen, pause, the end-of-round banner; tank.match.MatchFlow says
what the control keys do in each). pygame is imported only here and in tank.rendering."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from .match import Command, Decision, MatchFlow, Phase
from .scenario import TEAM_NAMES

if TYPE_CHECKING:
    from .keyboard import HumanPlayer


class NoDisplayError(RuntimeError):
    """SDL found no screen to open the play window on."""


INVISIBLE_DRIVERS = ("dummy", "offscreen")
WAIT_FPS = 30  # frame rate while waiting (start screen, pause, banner): keeps the window alive without a busy loop
PAUSE_LINES = ("PAUSED", "P  resume     R  new match     ESC  quit")


def _driver_chosen_by_user() -> bool:
    return "SDL_VIDEODRIVER" in os.environ


class PlayWindow:
    """The play window: draws each step at ``fps`` and passes the keyboard to the players.

    With players (``humans``) a match opens on the start screen and nothing steps until ENTER;
    P pauses, R starts a new match, ESC or closing the window quits (`quit` becomes True and
    `decision` says which). Bots only: play starts at once. Without a screen SDL silently falls
    back to an invisible window; that raises NoDisplayError unless the user chose such a driver
    (``SDL_VIDEODRIVER=dummy``, as the tests do), and then nothing waits, since nobody could
    press a key.

    ``events`` replaces SDL's event queue (``pygame.event.get``): a callable returning the
    events that came since its last call; the window then counts as watched, so tests drive it
    with scripted key events. ``clock`` gives the time in seconds, ``wait_fps`` the frame rate
    while waiting.
    """

    def __init__(self, humans: Sequence[HumanPlayer], legend: Sequence[Any], fps: int, tile_size: int, *,
                 events: Callable[[], Iterable[Any]] | None = None, clock: Callable[[], float] = time.monotonic,
                 wait_fps: int = WAIT_FPS) -> None:
        from .rendering import Renderer, import_pygame

        self.humans = list(humans)
        self.fps = fps
        self.wait_fps = wait_fps
        self.renderer = Renderer(tile_size, legend=legend)
        self._pygame = import_pygame()
        self._events = events if events is not None else self._pygame.event.get
        self._scripted = events is not None
        self.clock = clock
        self.flow = MatchFlow(people=bool(self.humans), watched=True)
        self.status: str | None = None  # the match tally in the HUD
        self._goal: str | None = None
        self._banner: list[str] = []
        self._round_begins = True
        self._opened = False
        self.visible = True

    @property
    def quit(self) -> bool:
        """True once the round's play must stop: ESC, R or the window closed (`decision` says which)."""
        return self.flow.decision is not None

    @property
    def decision(self) -> Decision | None:
        return self.flow.decision

    def start_round(self, humans: Sequence[HumanPlayer], status: str | None, goal: str | None = None) -> None:
        """The next episode played in this window is a new round, its players ``humans``;
        ``status`` goes in the HUD, ``goal`` (what wins the match) on the start screen."""
        self.humans, self.status, self._goal = list(humans), status, goal
        self._round_begins = True

    def new_match(self) -> None:
        """The next round begins a new match: with players, the start screen again."""
        self.flow.new_match()

    def before_step(self, game: Any) -> None:
        """Read the keyboard for the coming step; on the start screen or while paused, wait here."""
        for human in self.humans:
            human.new_frame(game)
        if not self._opened:
            self._open(game)
        if self._round_begins:
            self.flow.begin_round()
            self._round_begins = False
        self._poll(game)
        self._wait(game)

    def draw(self, game: Any, message: Any = None, fps: int | None = None) -> None:
        """Show the game (and ``message``: a line, or lines), waiting to keep to ``fps`` (default: the window's)."""
        selected = {human.selected for human in self.humans}
        self.renderer.show(game, self.fps if fps is None else fps, selected=selected, message=message,
                           status=self.status, handle_events=False)

    def show_outcome(self, game: Any, outcome: dict[str, str | None]) -> None:
        """Nothing: the play tool shows a round's end once it has counted it (`show_round_end`)."""

    def show_round_end(self, game: Any, lines: Sequence[str], *, final: bool, status: str | None = None) -> Decision:
        """The banner ``lines`` (how the round ended, the tally) with the keys that go on, until
        a key decides: ENTER the next round (``final``: the match is over, ENTER ends), R a new
        match, ESC quit; game keys do nothing. Bots only, the banner between rounds goes by itself.
        ``status``: the HUD's line now (the tally with this round)."""
        if not self._opened:
            self._open(game)
        self.status = status
        self.flow.round_over(self.clock(), final=final)
        if final:
            keys = "ENTER or ESC  quit     R  new match"
        elif self.flow.waits_for_people:
            keys = "ENTER  next round     R  new match     ESC  quit"
        else:
            keys = "next round in a moment     ESC  quit"
        self._banner = [*lines, keys]
        self._wait(game)
        return self.flow.decision

    def close(self) -> None:
        self.renderer.close()

    # ------------------------------------------------------------------ internals
    def _open(self, game: Any) -> None:
        self.draw(game)
        self._opened = True
        driver = self._pygame.display.get_driver()
        self.visible = driver not in INVISIBLE_DRIVERS
        if not self.visible and not _driver_chosen_by_user():
            raise NoDisplayError(f"SDL found no screen and fell back to its {driver!r} driver")
        self.flow.watched = self.visible or self._scripted

    def _poll(self, game: Any) -> None:
        """Apply the events since the last poll: control keys to the flow, game keys to the players while playing."""
        from .keyboard import control_command

        pygame, flow = self._pygame, self.flow
        for event in self._events():
            if event.type == pygame.QUIT:
                flow.command(Command.QUIT, self.clock())
            elif event.type == pygame.KEYDOWN:
                command = control_command(event.key)
                used = command is not None and flow.command(command, self.clock())
                if not used and flow.phase is Phase.PLAYING:
                    for human in self.humans:
                        human.key_down(event.key, game)
            elif event.type == pygame.KEYUP:
                for human in self.humans:
                    human.key_up(event.key)
            elif event.type == pygame.WINDOWFOCUSLOST:
                for human in self.humans:
                    human.release_all()

    def _wait(self, game: Any) -> None:
        while self.flow.waiting:
            self.draw(game, self._message(), fps=self.wait_fps)
            self._poll(game)
            self.flow.tick(self.clock())

    def _message(self) -> list[str]:
        phase = self.flow.phase
        if phase is Phase.START:
            return ["PRESS ENTER TO START", *([self._goal] if self._goal else []), "",
                    *start_screen_controls(self.humans), "", "P  pause     R  new match     ESC  quit"]
        return list(PAUSE_LINES) if phase is Phase.PAUSED else self._banner


def start_screen_controls(humans: Sequence[HumanPlayer]) -> list[str]:
    """Each player's keys, for the start screen."""
    lines = []
    for human in humans:
        lines.append(f"{TEAM_NAMES[human.team].upper()} ({human.scheme.name})")
        lines.extend(line.strip() for line in human.scheme.legend())
    return lines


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
