"""The terminal summary of a played episode: steps, outcome, team scores, each tank's return."""

from __future__ import annotations

from collections.abc import Sequence

from .episode import EpisodeResult
from .scenario import TEAM_NAMES


def episode_summary(result: EpisodeResult, teams_present: Sequence[int]) -> str:
    """Lines such as ``episode 57 steps: BLUE wins`` and ``  red: score -3.10 (red_0 -1.20, ...)``."""
    outcome = {None: "no winner", "draw": "a draw"}.get(result.winner, f"{str(result.winner).upper()} wins")
    lines = [f"{'episode' if result.completed else 'quit after'} {result.steps} steps: {outcome}"]
    for team_id in teams_present:
        team = TEAM_NAMES[team_id]
        per_agent = ", ".join(f"{a} {r:.2f}" for a, r in result.returns.items() if a.startswith(f"{team}_"))
        lines.append(f"  {team}: score {result.team_scores[team_id]:.2f} ({per_agent})")
    return "\n".join(lines)
