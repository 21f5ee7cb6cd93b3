"""The play window: draws the game each step, reads the keyboard for the players, pauses,
quits, and shows the outcome. pygame is imported only here and in tank.rendering."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from .scenario import TEAM_NAMES

if TYPE_CHECKING:
    from .keyboard import HumanPlayer


def outcome_message(outcome: dict[str, str | None]) -> str:
    """The end-of-episode banner: RED WINS, BLUE WINS, DRAW, TIME UP: DRAW, TIME UP, GAME OVER."""
    winner = outcome["winner"]
    if winner == "draw":
        return "TIME UP: DRAW - press a key" if outcome["reason"] == "time_up" else "DRAW - press a key"
    if winner is not None:
        return f"{winner.upper()} WINS - press a key"
    return "TIME UP - press a key" if outcome["reason"] == "time_up" else "GAME OVER - press a key"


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

    def show_outcome(self, game: Any, outcome: dict[str, str | None]) -> None:
        """Show how the episode ended (``env.outcome()``) until a key is pressed; skipped when
        the window is invisible (nobody could see the message)."""
        if self.visible:
            self.wait_for_key(game, outcome_message(outcome))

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
