"""A match in the play tool: rounds, the tally, how a round ended, and the phases of the window.

`RoundEnd` says how one round ended (the banner and the terminal use its words), `Match`
counts the rounds, and `MatchFlow` is what the window's control keys do in each phase (the
start screen, play, pause, the end-of-round banner): plain logic fed commands and times, so
tests drive it without a window or a clock. No pygame here.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from .scenario import TEAM_NAMES

# seconds during which a new banner ignores ENTER: it is also a shoot key, and a player
# still firing when the round ends must see the banner before a shot dismisses it
BANNER_GUARD_SECONDS = 0.8
# seconds the banner between two rounds stays up when no person plays (bots only)
BOTS_BANNER_SECONDS = 2.0


REASON_WORDS = {"time_up": "time up", "tanks_destroyed": "every tank destroyed",
                "agents_destroyed": "every tank destroyed", "base_destroyed": "the base destroyed"}


def outcome_phrase(winner: str | None, reason: str | None) -> str:
    """The outcome in a few words: "RED wins", "a draw", or (no winner: one team, scoring)
    the reason, "time up"."""
    if winner == "draw":
        return "a draw"
    if winner is not None:
        return f"{winner.upper()} wins"
    return REASON_WORDS.get(reason, reason.replace("_", " ")) if reason else "no winner"


def round_headline(outcome: Mapping[str, str | None]) -> str:
    """The banner's big line for ``env.outcome()``: RED WINS, BLUE WINS, DRAW, TIME UP: DRAW,
    TIME UP (one team), GAME OVER."""
    winner, reason = outcome["winner"], outcome["reason"]
    if winner == "draw":
        return "TIME UP: DRAW" if reason == "time_up" else "DRAW"
    if winner is not None:
        return f"{winner.upper()} WINS"
    return "TIME UP" if reason == "time_up" else "GAME OVER"


@dataclass(frozen=True)
class RoundEnd:
    """How one round ended: ``env.outcome()`` with what each losing team lost and the scores.

    ``lost``: team -> "base" (its base was destroyed) or "tanks" (none of its tanks is left),
    for the teams that lost. ``attributed``: without friendly fire a base or a tank can only
    fall to the other team, so the words may say who destroyed it.
    """

    winner: str | None
    reason: str | None
    teams: tuple[str, ...]
    scores: dict[str, float]
    lost: dict[str, str] = field(default_factory=dict)
    attributed: bool = True

    @classmethod
    def of(cls, outcome: Mapping[str, str | None], game: Any) -> RoundEnd:
        """The end of the round ``game`` (a tank.game.Game, as the env leaves it) played to ``outcome``."""
        teams = tuple(TEAM_NAMES[t] for t in game.teams_present)
        fallen = {TEAM_NAMES[base.team] for base in game.bases if not base.alive}
        standing = {TEAM_NAMES[tank.team] for tank in game.tanks if tank.alive}
        lost = {team: "base" if team in fallen else "tanks" for team in teams if team in fallen or team not in standing}
        return cls(outcome["winner"], outcome["reason"], teams,
                   {TEAM_NAMES[t]: float(game.scores[t]) for t in game.teams_present}, lost,
                   attributed=not game.rules.friendly_fire)

    @property
    def headline(self) -> str:
        """The banner's big line (`round_headline`)."""
        return round_headline({"winner": self.winner, "reason": self.reason})

    @property
    def how(self) -> str:
        """How it ended, or "" where the outcome says it all: "RED destroyed the BLUE base",
        "RED destroyed every BLUE tank", "time up, score RED 1.20 - BLUE -0.40", ..."""
        if len(self.teams) < 2:
            return ""  # one team: the outcome phrase is the reason; its score is said beside it
        if self.reason == "time_up":
            return f"time up, score {self.score_text()}"
        if self.reason not in ("base_destroyed", "tanks_destroyed"):
            return ""
        if self.winner in self.teams:
            loss = self._loss(next(team for team in self.teams if team != self.winner))
            return f"{self.winner.upper()} destroyed {loss}" if self.attributed else f"{loss} destroyed"
        losses = " and ".join(self._loss(team) for team in self.teams if team in self.lost)
        return f"{losses} destroyed in the same step"

    def _loss(self, team: str) -> str:
        return f"the {team.upper()} base" if self.lost.get(team) == "base" else f"every {team.upper()} tank"

    def score_text(self) -> str:
        """"RED 1.20 - BLUE -0.40", or "2.50" for one team."""
        if len(self.teams) == 1:
            return f"{self.scores[self.teams[0]]:.2f}"
        return " - ".join(f"{team.upper()} {self.scores[team]:.2f}" for team in self.teams)


class Match:
    """The rounds of one match and its tally.

    With two teams a round won counts for its winner, a draw for neither; the match ends once
    the leader can no longer be caught (of 3 rounds: at 2 wins; of 5: at 3 wins, or 2-0 with one
    round to go) or after ``rounds`` rounds, and the team with more round wins takes it. With one team (scoring) every
    round is played and the tally is the scores.
    """

    def __init__(self, rounds: int, teams: Sequence[str]) -> None:
        if rounds < 1:
            raise ValueError(f"Match: rounds must be >= 1, got {rounds}")
        self.rounds = rounds
        self.teams = tuple(teams)
        self.ends: list[RoundEnd] = []

    def add(self, end: RoundEnd) -> None:
        """Count a round played to its end."""
        if self.over:
            raise ValueError(f"Match: all {self.rounds} rounds are decided; no round {len(self.ends) + 1}")
        self.ends.append(end)

    @property
    def played(self) -> int:
        return len(self.ends)

    @property
    def current_round(self) -> int:
        """The number of the round being played (or, once the match is over, the last one)."""
        return self.played if self.over else self.played + 1

    def wins(self, team: str) -> int:
        return sum(1 for end in self.ends if end.winner == team)

    @property
    def draws(self) -> int:
        return sum(1 for end in self.ends if end.winner == "draw")

    @property
    def two_teams(self) -> bool:
        return len(self.teams) == 2

    @property
    def over(self) -> bool:
        if self.played >= self.rounds:
            return True
        if not self.two_teams:
            return False
        red, blue = (self.wins(team) for team in self.teams)
        return abs(red - blue) > self.rounds - self.played

    def tally(self) -> str:
        """"RED 1 - 0 BLUE" (", 1 draw" after draws); one team: the scores so far."""
        if not self.two_teams:
            scores = ", ".join(end.score_text() for end in self.ends)
            return f"scores {scores}" if scores else "no round played yet"
        first, second = self.teams
        draws = f", {self.draws} draw{'s' if self.draws != 1 else ''}" if self.draws else ""
        return f"{first.upper()} {self.wins(first)} - {self.wins(second)} {second.upper()}{draws}"

    def status(self) -> str:
        """The HUD line: "RED 1 - 0 BLUE, round 2 of 3" (only the round for a one-round match)."""
        where = f"round {self.current_round} of {self.rounds}"
        if self.rounds == 1:
            return where
        return f"{self.tally()}, {where}" if self.two_teams or self.played else where

    def goal(self) -> str:
        """What wins the match, for the start screen."""
        if self.rounds == 1:
            return "one round"
        if not self.two_teams:
            return f"{self.rounds} rounds"
        return f"best of {self.rounds}: first to {self.rounds // 2 + 1} round wins"

    def result(self) -> str:
        """The match in one line: "RED wins, RED 2 - 1 BLUE", "a draw, RED 1 - 1 BLUE, 1 draw", ...,
        or where it stood if it was not played to its end."""
        if not self.over:
            return f"stopped after {self.played} of {self.rounds} rounds, {self.tally()}"
        if not self.two_teams:
            return f"{self.played} rounds, {self.tally()}"
        first, second = self.teams
        if self.wins(first) == self.wins(second):
            return f"a draw, {self.tally()}"
        leader = first if self.wins(first) > self.wins(second) else second
        return f"{leader.upper()} wins, {self.tally()}"


class Phase(enum.Enum):
    """Where the play window is in a match."""

    START = "start"  # the start screen: nothing steps until ENTER
    PLAYING = "playing"
    PAUSED = "paused"
    ROUND_OVER = "round over"  # the banner: waits for ENTER (next round), R or ESC


class Command(enum.Enum):
    """What a control key asks for (tank.keyboard.CONTROL_KEYS maps the keys)."""

    ENTER = "enter"  # start, next round
    PAUSE = "pause"
    RESTART = "restart"
    QUIT = "quit"


class Decision(enum.Enum):
    """How a round's play stops: the loop plays the next round, a new match, or ends."""

    NEXT = "next"
    RESTART = "restart"
    QUIT = "quit"


class MatchFlow:
    """The phases of the play window and what the control keys do in each.

    ``people``: someone plays (the window opens on the start screen and the banner waits for
    them); without (bots only) play starts at once and the banner between rounds goes by itself
    after ``BOTS_BANNER_SECONDS``. ``watched``: someone can see the window; an unwatched one
    (SDL's invisible dummy driver, nobody to press a key) never waits. The last round's banner
    waits for ENTER or ESC whenever the window is watched.

    ENTER starts play on the start screen and, on a banner, plays the next round (ends the match
    after its last round; ignored for ``BANNER_GUARD_SECONDS``, as it is also a shoot key);
    P pauses and resumes play; R starts a new match (from play, pause or a banner); ESC quits.
    While playing, ENTER is no command: it goes to the players.
    """

    def __init__(self, *, people: bool, watched: bool) -> None:
        self.people = people
        self.watched = watched  # the window sets it once it knows its display
        self.phase = Phase.START
        self.decision: Decision | None = None
        self._awaiting_start = True
        self._final = False
        self._shown_at = 0.0

    @property
    def waits_for_people(self) -> bool:
        return self.people and self.watched

    def begin_round(self) -> None:
        """A round begins: the start screen for the first round of a match played by people,
        else straight into play."""
        self.decision = None
        self.phase = Phase.START if self._awaiting_start and self.waits_for_people else Phase.PLAYING
        self._awaiting_start = False

    def new_match(self) -> None:
        """The next round begins a new match (the start screen again)."""
        self._awaiting_start = True

    def round_over(self, now: float, *, final: bool) -> None:
        """Show the banner from ``now``; ``final``: the match is over with this round."""
        self.phase, self._final, self._shown_at, self.decision = Phase.ROUND_OVER, final, now, None
        if not self.watched:
            self.decision = Decision.QUIT if final else Decision.NEXT

    @property
    def waiting(self) -> bool:
        """True while nothing steps: the start screen, pause, a banner not yet dismissed (never
        in an unwatched window)."""
        return self.watched and self.decision is None and self.phase is not Phase.PLAYING

    def command(self, command: Command, now: float) -> bool:
        """Apply a control key at time ``now``; False if it means nothing now (ENTER while
        playing is then a game key)."""
        phase = self.phase
        if command is Command.QUIT:
            self.decision = Decision.QUIT
        elif command is Command.PAUSE and phase in (Phase.PLAYING, Phase.PAUSED):
            self.phase = Phase.PAUSED if phase is Phase.PLAYING else Phase.PLAYING
        elif command is Command.RESTART and phase is not Phase.START:
            self.decision = Decision.RESTART
        elif command is Command.ENTER and phase is Phase.START:
            self.phase = Phase.PLAYING
        elif command is Command.ENTER and phase is Phase.ROUND_OVER:
            if now - self._shown_at >= BANNER_GUARD_SECONDS:
                self.decision = Decision.QUIT if self._final else Decision.NEXT
        else:  # ENTER while playing is a shoot key; any other command that means nothing now is dropped
            return not (command is Command.ENTER and phase is Phase.PLAYING)
        return True

    def tick(self, now: float) -> None:
        """Time passes: without people the banner between rounds goes after its seconds."""
        if (self.phase is Phase.ROUND_OVER and self.decision is None and not self.waits_for_people
                and not self._final and now - self._shown_at >= BOTS_BANNER_SECONDS):
            self.decision = Decision.NEXT


def round_banner(end: RoundEnd, match: Match) -> list[str]:
    """The end-of-round banner's lines (the window adds the keys that go on): the outcome, how
    it ended, and the match (its tally and the round next, or its result once it is over)."""
    lines = [end.headline, end.how or f"score {end.score_text()}"]
    if match.rounds > 1:
        lines.append(f"MATCH: {match.result()}" if match.over else f"{match.status()} next")
    return lines
