"""python -m cleanrl_marl.league: round-robin games rated on one scale; a synthetic tournament whose order is known."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("openskill")

from cleanrl_marl import league  # noqa: E402 (after the skip: the league needs openskill)
from cleanrl_marl.checkpoints import Checkpoint, load_checkpoint  # noqa: E402
from cleanrl_marl.evaluation import make_eval_env, rollout  # noqa: E402
from cleanrl_marl.play import pretrained_path  # noqa: E402
from tank.controllers import BotController  # noqa: E402
from tank.episode import run_episode  # noqa: E402
from tank.game import DOWN, LEFT, RIGHT, UP  # noqa: E402

# a synthetic league: each player's strength, listed out of order (so nothing comes out sorted by accident)
STRENGTHS = {"c": 2.0, "a": 0.0, "d": 3.0, "b": 1.0}
KNOWN_ORDER = ["d", "c", "b", "a"]


def synthetic_results(games: int, seed: int = 0, draw_rate: float = 0.1) -> list[league.GameResult]:
    """The league's schedule of STRENGTHS' players, each game decided at random: a draw with ``draw_rate``, else red
    wins with probability 1 / (1 + exp(-1.5 (red's strength - blue's))), 82% for one step of strength."""
    rng = np.random.default_rng(seed)
    results = []
    for fixture in league.schedule(list(STRENGTHS), games):
        red_wins = 1 / (1 + math.exp(-1.5 * (STRENGTHS[fixture.red] - STRENGTHS[fixture.blue])))
        winner = "draw" if rng.random() < draw_rate else "red" if rng.random() < red_wins else "blue"
        results.append(league.GameResult(fixture.red, fixture.blue, fixture.seed, winner, "synthetic", 1))
    return results


def by_player(ratings: list[league.Rating]) -> dict[str, league.Rating]:
    return {rating.player: rating for rating in ratings}


def test_a_synthetic_tournament_comes_out_in_its_known_order():
    ratings = league.rate(synthetic_results(40), list(STRENGTHS))
    assert [rating.player for rating in ratings] == KNOWN_ORDER
    mus = [rating.mu for rating in ratings]
    assert mus == sorted(mus, reverse=True)  # by mu too, not only by the ordinal the table is sorted by
    for rating in ratings:
        assert rating.ordinal == pytest.approx(rating.mu - 3 * rating.sigma)


def test_the_stronger_player_always_winning_orders_the_ratings_whichever_side_it_plays():
    results = [league.GameResult(f.red, f.blue, f.seed, "red" if STRENGTHS[f.red] > STRENGTHS[f.blue] else "blue",
                                 "synthetic", 1) for f in league.schedule(list(STRENGTHS), 6)]
    assert {game.winner for game in results} == {"red", "blue"}  # the winners play both sides
    assert [rating.player for rating in league.rate(results, list(STRENGTHS))] == KNOWN_ORDER


def test_the_uncertainty_shrinks_with_more_games():
    results = synthetic_results(40)
    pairs = len(STRENGTHS) * (len(STRENGTHS) - 1) // 2
    few, more, all_games = (by_player(league.rate(results[: rounds * pairs], list(STRENGTHS)))
                            for rounds in (4, 12, 40))
    start = league.rate([], list(STRENGTHS))[0].sigma
    for player in STRENGTHS:
        assert start > few[player].sigma > more[player].sigma > all_games[player].sigma


def test_a_rerun_rates_the_same_games_the_same():
    results = synthetic_results(10, seed=3)
    assert league.rate(results, list(STRENGTHS)) == league.rate(list(results), list(STRENGTHS))


def test_a_win_raises_the_winner_a_draw_between_equals_changes_no_mean():
    start = league.rate([], ["x", "y"])[0].mu
    blue_wins = by_player(league.rate([league.GameResult("x", "y", 1, "blue", "base_destroyed", 40)], ["x", "y"]))
    assert blue_wins["y"].mu > start > blue_wins["x"].mu
    draws = [league.GameResult(*(("x", "y") if k % 2 else ("y", "x")), k, "draw", "time_up", 500) for k in range(8)]
    drawn = by_player(league.rate(draws, ["x", "y"]))
    assert drawn["x"].mu == pytest.approx(start, abs=1e-9) and drawn["y"].mu == pytest.approx(start, abs=1e-9)
    assert drawn["x"].sigma < league.rate([], ["x"])[0].sigma  # a draw is still information


def test_rate_refuses_a_game_without_a_winner():
    with pytest.raises(ValueError, match="x \\(red\\) vs y \\(blue\\), seed 7: winner None"):
        league.rate([league.GameResult("x", "y", 7, None, "agents_destroyed", 3)], ["x", "y"])


def test_the_schedule_plays_every_pair_both_ways_round_from_the_same_start_states():
    fixtures = league.schedule(["p", "q", "r"], 6, first_seed=100)
    assert len(fixtures) == 3 * 6
    for a, b in (("p", "q"), ("p", "r"), ("q", "r")):
        as_red = sorted(f.seed for f in fixtures if (f.red, f.blue) == (a, b))
        as_blue = sorted(f.seed for f in fixtures if (f.red, f.blue) == (b, a))
        assert as_red == as_blue == [100, 101, 102]
    assert [(f.red, f.blue) for f in fixtures[:3]] == [("p", "q"), ("p", "r"), ("q", "r")]  # round 0 of every pair
    with pytest.raises(ValueError, match="--games: an even number"):
        league.schedule(["p", "q"], 3)


def test_record_counts_a_players_games_by_opponent_and_side():
    results = [league.GameResult("x", "y", 1, "red", "", 1), league.GameResult("y", "x", 1, "red", "", 1),
               league.GameResult("x", "z", 2, "draw", "", 1), league.GameResult("z", "x", 2, "red", "", 1)]
    assert league.record(results, "x") == league.Record(won=1, drawn=1, lost=2)
    assert league.record(results, "x", "y") == league.Record(won=1, lost=1)
    assert league.record(results, "x", "z", "blue") == league.Record(lost=1)
    assert str(league.record(results, "y")) == "1 / 0 / 1"


def test_a_bot_playing_blue_plays_as_the_envs_own_bot():
    # the rusher and the defender draw no random numbers: through the mirror (blue) the defender plays the game the
    # env's own bot plays, to the last state
    env = league.make_league_env("battle", max_steps=80)
    played = league.play_game(env, league.parse_player("bot:rush"), league.parse_player("bot:defend"), 60_000)
    from tank import battle_v0

    own_bot = battle_v0.parallel_env(bot_difficulty="defend", mirror_blue=True, max_cycles=80)
    result = run_episode(own_bot, dict.fromkeys(own_bot.possible_agents, BotController("rush")), seed=60_000)
    assert (played.winner, played.reason, played.steps) == (result.winner, result.reason, result.steps)
    np.testing.assert_array_equal(env.state(), own_bot.state())


def test_a_checkpoint_playing_red_plays_as_its_evaluation_does():
    checkpoint = load_checkpoint(pretrained_path("battle"))
    env = league.make_league_env("battle")
    played = league.play_game(env, league.parse_player("pretrained:battle"), league.parse_player("bot:rush"), 60_001)
    stats = rollout(checkpoint.policy(), make_eval_env(checkpoint, 1, opponent="bot:rush"), seed=60_001)
    assert (played.winner, played.reason, played.steps) == (stats.outcomes[0]["winner"], stats.outcomes[0]["reason"],
                                                            stats.length[0])


class _Push:
    """A controller that always pushes the same way."""

    def __init__(self, move_x: float, move_y: float):
        self.action = np.array([move_x, move_y, -1.0], dtype=np.float32)

    def act(self, agent, observation, game):
        return self.action.copy()


def test_masked_moves_zero_a_push_into_a_blocked_side_in_the_map_frame():
    env = league.make_league_env("battle")
    env.reset(seed=1)
    # each push in the controller's own frame, and the side of the map it points to (a mirrored view's up is down)
    pushes = {False: {(0, 1): UP, (1, 0): RIGHT, (0, -1): DOWN, (-1, 0): LEFT},
              True: {(0, 1): DOWN, (1, 0): RIGHT, (0, -1): UP, (-1, 0): LEFT}}
    blocked_seen = 0
    for tank in env.game.tanks:
        mirrored = tank.agent.startswith("blue_")
        free = env.game.free_directions(tank)
        for (move_x, move_y), side in pushes[mirrored].items():
            action = league.MaskedMoves(_Push(move_x, move_y), mirrored).act(tank.agent, None, env.game)
            expected = (move_x, move_y) if free[side] else (0.0, 0.0)
            assert tuple(action[:2]) == expected and action[2] == -1.0
            blocked_seen += not free[side]
    assert blocked_seen > 0  # some tank stands beside a wall or the edge: the mask had something to do


def test_a_checkpoint_trained_with_the_mask_plays_with_it_alone():
    def player(action_mask):
        return league.Player("x", checkpoint=Checkpoint(Path("x"), {"args": {"env": "tank_battle",
                                                                             "action_mask": action_mask}}))

    assert player(True).masked and not player(False).masked
    assert not league.parse_player("bot:hard").masked and not league.parse_player("pretrained:battle").masked


def test_a_tiny_league_runs_end_to_end_and_writes_its_table(tmp_path, capsys):
    out = tmp_path / "league"
    league.main(["bot:easy", "bot:rush", "pretrained:battle", "--games", "2", "--max-steps", "20", "--out", str(out)])
    printed = capsys.readouterr().out
    table = (out / "league.md").read_text()
    assert table in printed
    for name in ("bot:easy", "bot:rush", "pretrained:battle"):
        assert f"| {name} |" in table
    with open(out / "league_games.csv") as file:
        games = list(csv.DictReader(file))
    assert len(games) == 3 * 2
    assert {(g["red"], g["blue"], g["seed"]) for g in games} >= {("bot:easy", "bot:rush", "60000"),
                                                                 ("bot:rush", "bot:easy", "60000")}
    assert all(int(g["steps"]) <= 20 and g["winner"] in ("red", "blue", "draw") for g in games)
    with open(out / "league.csv") as file:
        rows = list(csv.DictReader(file))
    assert [int(row["won"]) + int(row["drawn"]) + int(row["lost"]) for row in rows] == [4, 4, 4]
    assert (out / "league.png").stat().st_size > 0 and (out / "league.svg").stat().st_size > 0


@pytest.mark.parametrize("argv, message", [
    (["bot:esy", "bot:easy"], "error: bot:esy: unknown bot (did you mean bot:easy?); the bots: bot:easy, bot:hard"),
    (["hard", "bot:easy"], "error: hard: no such file, nor a player's name (did you mean bot:hard?)"),
    (["pretrained:batle", "bot:easy"],
     "error: pretrained:batle: unknown shipped team (did you mean pretrained:battle?)"),
    (["gone.cleanrl_model", "bot:easy"], "error: gone.cleanrl_model: no such file"),
    (["pretrained:scoring", "bot:easy"], "trained on 'tank_scoring'; a league plays tank battle teams"),
    (["bot:easy", "bot:easy"], "error: bot:easy: given twice"),
    (["bot:easy"], "error: a league needs at least two players, got 1"),
    (["bot:easy", "bot:hard", "--games", "3"], "error: --games: an even number of at least 2"),
])
def test_bad_players_are_one_line_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        league.main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
