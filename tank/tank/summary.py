"""The terminal summary of a played episode: steps, how it ended, team scores, each tank's return."""

from __future__ import annotations

from collections.abc import Sequence

from .episode import EpisodeResult
from .match import outcome_phrase
from .scenario import TEAM_NAMES


def episode_summary(result: EpisodeResult, teams_present: Sequence[int], how: str = "",
                    title: str | None = None) -> str:
    """Lines such as ``episode 57 steps: BLUE wins (BLUE destroyed the RED base)`` and
    ``  red: score -3.10 (red_0 -1.20, ...)``. ``how``: how it ended (tank.match.RoundEnd.how);
    ``title``: what was played, e.g. ``round 2 of 3`` (``round 2 of 3, 57 steps: ...``)."""
    steps = f"{result.steps} step{'' if result.steps == 1 else 's'}"
    if not result.completed:
        first = f"quit after {steps}" if title is None else f"{title}: quit after {steps}"
    else:
        head = f"episode {steps}" if title is None else f"{title}, {steps}"
        first = f"{head}: {outcome_phrase(result.winner, result.reason)}" + (f" ({how})" if how else "")
    lines = [first]
    for team_id in teams_present:
        team = TEAM_NAMES[team_id]
        per_agent = ", ".join(f"{a} {r:.2f}" for a, r in result.returns.items() if a.startswith(f"{team}_"))
        lines.append(f"  {team}: score {result.team_scores[team_id]:.2f} ({per_agent})")
    return "\n".join(lines)
