"""Keyboard schemes, the mapping from held keys to a tank action, and the keyboard player.

A human steers one tank of their team at a time; the switch key selects the next live
tank. The action is the env's ``[move_x, move_y, shoot]`` with move_y > 0 meaning up.
Exactly one move axis is non-zero: when several arrow keys are held, the one pressed
last wins, so diagonals never depend on the env's tie-breaking.
"""

from __future__ import annotations

import os
from collections.abc import Container
from dataclasses import dataclass
from typing import Any

import numpy as np

from .controllers import Controller
from .match import Command

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame  # noqa: E402  (key codes; this module is only used by the play tool)

# direction -> (move_x, move_y), joystick convention: +y is up.
DIRECTIONS: dict[str, tuple[float, float]] = {
    "up": (0.0, 1.0), "down": (0.0, -1.0), "left": (-1.0, 0.0), "right": (1.0, 0.0),
}
SHOOT, HOLD_FIRE = 1.0, -1.0


@dataclass(frozen=True)
class KeyScheme:
    """The keys of one player; each action may have several keys."""

    name: str
    up: tuple[int, ...]
    down: tuple[int, ...]
    left: tuple[int, ...]
    right: tuple[int, ...]
    shoot: tuple[int, ...]
    switch: tuple[int, ...]
    move_label: str
    shoot_label: str
    switch_label: str

    def direction_keys(self) -> dict[str, tuple[int, ...]]:
        """Direction name -> its keys, in the fixed priority order up, down, left, right."""
        return {"up": self.up, "down": self.down, "left": self.left, "right": self.right}

    def direction_of(self, key: int) -> str | None:
        """The direction a key steers, or None if it is not a move key of this scheme."""
        for direction, keys in self.direction_keys().items():
            if key in keys:
                return direction
        return None

    def keys(self) -> set[int]:
        """Every key this scheme reads."""
        return {k for keys in (*self.direction_keys().values(), self.shoot, self.switch) for k in keys}

    def legend(self) -> list[str]:
        """Legend lines: move, shoot, switch."""
        return [f"  {self.move_label}  move", f"  {self.shoot_label}  shoot", f"  {self.switch_label}  next tank"]


PLAYER_ONE = KeyScheme(
    name="player 1",
    up=(pygame.K_w,), down=(pygame.K_s,), left=(pygame.K_a,), right=(pygame.K_d,),
    shoot=(pygame.K_SPACE,), switch=(pygame.K_TAB,),
    move_label="W A S D", shoot_label="SPACE", switch_label="TAB",
)
PLAYER_TWO = KeyScheme(
    name="player 2",
    up=(pygame.K_UP,), down=(pygame.K_DOWN,), left=(pygame.K_LEFT,), right=(pygame.K_RIGHT,),
    shoot=(pygame.K_RETURN, pygame.K_KP_ENTER), switch=(pygame.K_RSHIFT,),
    move_label="ARROWS", shoot_label="ENTER", switch_label="RIGHT SHIFT",
)
# A lone player (player vs bot) may use either hand's keys.
SOLO = KeyScheme(
    name="player",
    up=PLAYER_ONE.up + PLAYER_TWO.up, down=PLAYER_ONE.down + PLAYER_TWO.down,
    left=PLAYER_ONE.left + PLAYER_TWO.left, right=PLAYER_ONE.right + PLAYER_TWO.right,
    shoot=PLAYER_ONE.shoot + PLAYER_TWO.shoot, switch=PLAYER_ONE.switch + PLAYER_TWO.switch,
    move_label="WASD / ARROWS", shoot_label="SPACE / ENTER", switch_label="TAB / R-SHIFT",
)
GLOBAL_KEYS_LEGEND = ["  ENTER  start / next round", "  P  pause / resume", "  R  new match", "  ESC  quit"]


def control_command(key: int) -> Command | None:
    """The window command of a control key (tank.match.MatchFlow says what it does when), or None.
    ENTER is also a shoot key: while a round is played it goes to the players."""
    return _CONTROL_KEYS.get(key)


_CONTROL_KEYS = {
    pygame.K_RETURN: Command.ENTER, pygame.K_KP_ENTER: Command.ENTER, pygame.K_p: Command.PAUSE,
    pygame.K_r: Command.RESTART, pygame.K_ESCAPE: Command.QUIT,
}


def keys_to_action(held: Container[int], scheme: KeyScheme, last_direction: str | None = None) -> np.ndarray:
    """The float32 action [move_x, move_y, shoot] for the keys in ``held``.

    ``held`` is any container of pygame key codes (a set in tests, the play tool's set
    of held keys). ``last_direction`` is the most recently pressed direction: it wins
    while held; otherwise the first held of up, down, left, right. No move key: stay.
    """
    held_directions = [d for d, keys in scheme.direction_keys().items() if any(k in held for k in keys)]
    move = (0.0, 0.0)
    if held_directions:
        chosen = last_direction if last_direction in held_directions else held_directions[0]
        move = DIRECTIONS[chosen]
    shoot = SHOOT if any(k in held for k in scheme.shoot) else HOLD_FIRE
    return np.array([move[0], move[1], shoot], dtype=np.float32)


class HumanPlayer:
    """One person at the keyboard, steering one tank of ``team`` at a time.

    The play window feeds key events in (`key_down`, `key_up`) and calls `new_frame`
    before each step; the selected tank gets the keyboard action and the team's other
    tanks are driven by ``teammates``. A key pressed and released between two steps
    still counts for the next step, so quick taps are never lost.
    """

    def __init__(self, scheme: KeyScheme, team: int, agents: list[str], teammates: Controller) -> None:
        if not agents:
            raise ValueError(f"HumanPlayer ({scheme.name}): team {team} has no tanks to control")
        self.scheme = scheme
        self.team = team
        self.agents = agents
        self.teammates = teammates
        self.selected = agents[0]
        self.held: set[int] = set()
        self.tapped: set[int] = set()  # pressed since the last step
        self.last_direction: str | None = None
        self.name = f"keyboard:{scheme.name}"

    def key_down(self, key: int, game: Any) -> None:
        """Note a key press; the switch key selects the next live tank of the team."""
        if key not in self.scheme.keys():
            return
        self.held.add(key)
        self.tapped.add(key)
        direction = self.scheme.direction_of(key)
        if direction is not None:
            self.last_direction = direction
        if key in self.scheme.switch:
            self.select_next(game)

    def key_up(self, key: int) -> None:
        self.held.discard(key)

    def release_all(self) -> None:
        """Forget held keys (the window lost focus and will not report their release)."""
        self.held.clear()

    def new_frame(self, game: Any) -> None:
        """Start collecting the keys of the next step; keep the selection on a live tank."""
        self.tapped.clear()
        self.keep_selection_alive(game)

    def select_next(self, game: Any) -> None:
        """Select the next live tank after the current one (wrapping round)."""
        alive = {t.agent for t in game.tanks if t.alive}
        start = self.agents.index(self.selected)
        for offset in range(1, len(self.agents) + 1):
            candidate = self.agents[(start + offset) % len(self.agents)]
            if candidate in alive:
                self.selected = candidate
                return

    def keep_selection_alive(self, game: Any) -> None:
        """If the selected tank has been destroyed, move to a live one."""
        if not any(t.agent == self.selected and t.alive for t in game.tanks):
            self.select_next(game)

    def act(self, agent: str, observation: np.ndarray, game: Any) -> np.ndarray:
        if agent == self.selected:
            return keys_to_action(self.held | self.tapped, self.scheme, self.last_direction)
        return self.teammates.act(agent, observation, game)
