"""A match in the play window, driven by scripted key events: the paused start, pause, the end-of-round
banner that game keys do not close, the next round and its tally, restart, quit; the match rules and the
words that say how a round ended."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np
import pytest

import tank.play
from tank.keyboard import SOLO, control_command, pygame
from tank.match import (
    BANNER_GUARD_SECONDS, BOTS_BANNER_SECONDS, Command, Decision, Match, MatchFlow, Phase, RoundEnd, round_banner,
    round_headline,
)
from tank.play import main, round_record_path
from tank.recording import load_episode
from tank.window import PlayWindow

# red's tank one tile left of the free tile beside the blue base: D (right) and SPACE take the base at the
# first step. Blue stands still (a policy given in code), far from the red base.
DUEL = """
R.b..
.....
.....
.....
B...r
"""
GAME_KEYS = (pygame.K_w, pygame.K_a, pygame.K_s, pygame.K_d, pygame.K_SPACE, pygame.K_TAB, pygame.K_UP,
             pygame.K_DOWN, pygame.K_LEFT, pygame.K_RIGHT, pygame.K_RSHIFT)


def _stand_still(agent, observation_space, action_space):
    return lambda observation: np.array([0.0, 0.0, -1.0], np.float32)


def press(*keys: int) -> list:
    return [pygame.event.Event(pygame.KEYDOWN, key=key, mod=0, unicode="", scancode=0) for key in keys]


def release(*keys: int) -> list:
    return [pygame.event.Event(pygame.KEYUP, key=key, mod=0, unicode="", scancode=0) for key in keys]


class Clock:
    """The window's clock, moved on by the script: no test sleeps."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def until(window, phase):
    """Poll with no key until the window is in ``phase`` (each poll while playing is one step)."""
    while window.flow.phase is not phase:
        yield []


@pytest.fixture
def duel_map(make_scenario, tmp_path):
    make_scenario(DUEL, {"spawn_jitter": 0}, blue_base={"hp": 1.0})
    (path,) = tmp_path.glob("scenario_*.xlsx")  # the workbook make_scenario wrote
    return path


@pytest.fixture
def scripted(monkeypatch):
    """``scripted(script)``: the play tool's window reads its events from ``script(window, clock)``, a
    generator yielding the events of each poll; the window records the game and message it last drew."""
    clock = Clock()
    windows = []

    def install(script):
        class ScriptedWindow(PlayWindow):
            def __init__(self, humans, legend, fps, tile_size):
                super().__init__(humans, legend, fps, tile_size, events=self._next_events, clock=clock, wait_fps=0)
                self.game = self.message = None
                self._script = script(self, clock)
                self.polls = 0
                windows.append(self)

            def draw(self, game, message=None, fps=None):
                self.game, self.message = game, message
                super().draw(game, message, fps)

            def _next_events(self):
                self.polls += 1
                assert self.polls < 5000, "the window kept polling: the script never ended the match"
                try:
                    return next(self._script)
                except StopIteration:
                    raise AssertionError("the window polled past the end of the script") from None

        monkeypatch.setattr(tank.play, "PlayWindow", ScriptedWindow)
        return windows

    return install


def _pvb(duel_map, tmp_path, *extra):
    return ["--mode", "pvb", "--scenario", str(duel_map), "--fps", "0", "--seed", "4", "--max-steps", "6",
            "--record", str(tmp_path / "game.npz"), *extra]


def test_a_match_played_from_the_keyboard(scripted, duel_map, tmp_path, capsys):
    seen = {}

    def script(window, clock):
        # the start screen: nothing steps, whatever game key is pressed, until ENTER
        for keys in ([], press(*GAME_KEYS), press(pygame.K_p), release(*GAME_KEYS), []):
            yield keys
            assert window.flow.phase is Phase.START and window.game.step_count == 0
        assert window.message[0] == "PRESS ENTER TO START"
        assert "best of 3: first to 2 round wins" in window.message
        assert "WASD / ARROWS  move" in window.message and "P  pause     R  new match     ESC  quit" in window.message
        assert window.status == "RED 0 - 0 BLUE, round 1 of 3"
        yield press(pygame.K_RETURN, pygame.K_d, pygame.K_SPACE)  # start, drive right and fire
        # round 1: the blue base falls at the first step; the banner waits
        assert window.flow.phase is Phase.ROUND_OVER and window.game.step_count == 1
        for keys in (press(*GAME_KEYS), press(pygame.K_p), press(pygame.K_RETURN), [], press(pygame.K_KP_ENTER)):
            yield keys  # game keys never close it; ENTER right after it appeared (a shot, still) does not either
            assert window.flow.phase is Phase.ROUND_OVER and window.decision is None
        seen["banner 1"] = window.message
        assert window.status == "RED 1 - 0 BLUE, round 2 of 3", "the HUD has this round's tally"
        clock.now += BANNER_GUARD_SECONDS
        yield press(pygame.K_RETURN)
        # round 2 begins at once, the tally in the HUD; P pauses it
        assert window.flow.phase is Phase.PLAYING and window.game.step_count == 0
        assert window.status == "RED 1 - 0 BLUE, round 2 of 3"
        yield []
        yield []
        yield press(pygame.K_p)
        for keys in ([], press(pygame.K_d, pygame.K_SPACE), [], press(pygame.K_RETURN)):
            yield keys
            assert window.flow.phase is Phase.PAUSED and window.game.step_count == 2
        assert window.message[0] == "PAUSED"
        yield release(pygame.K_d, pygame.K_SPACE) + press(pygame.K_p)  # resume, and nothing pressed: time runs out
        yield from until(window, Phase.ROUND_OVER)
        assert window.game.step_count == 6
        seen["banner 2"] = window.message
        clock.now += BANNER_GUARD_SECONDS
        yield press(pygame.K_KP_ENTER)
        yield press(pygame.K_RIGHT, pygame.K_RETURN)  # round 3: the arrow and ENTER are the player's keys now
        assert window.flow.phase is Phase.ROUND_OVER and window.game.step_count == 1
        seen["banner 3"] = window.message
        assert window.status == "RED 2 - 0 BLUE, 1 draw, round 3 of 3"
        clock.now += BANNER_GUARD_SECONDS
        yield press(pygame.K_SPACE, pygame.K_RETURN)  # the match is over: ENTER ends it

    scripted(script)
    assert main(_pvb(duel_map, tmp_path), policy_factories={"blue": _stand_still}) == 0
    assert seen["banner 1"] == ["RED WINS", "RED destroyed the BLUE base", "RED 1 - 0 BLUE, round 2 of 3 next",
                                "ENTER  next round     R  new match     ESC  quit"]
    assert seen["banner 2"][0] == "TIME UP: DRAW" and seen["banner 2"][1].startswith("time up, score RED ")
    assert seen["banner 2"][2] == "RED 1 - 0 BLUE, 1 draw, round 3 of 3 next"
    assert seen["banner 3"][2:] == ["MATCH: RED wins, RED 2 - 0 BLUE, 1 draw", "ENTER or ESC  quit     R  new match"]
    out = capsys.readouterr().out.splitlines()
    ends = [line for line in out if line.startswith(("round", "match"))]
    assert ends[0] == "round 1 of 3, 1 step: RED wins (RED destroyed the BLUE base)"
    assert ends[1].startswith("round 2 of 3, 6 steps: a draw (time up, score RED ")
    assert ends[2:] == ["round 3 of 3, 1 step: RED wins (RED destroyed the BLUE base)",
                        "match: RED wins, RED 2 - 0 BLUE, 1 draw"]
    for number, (steps, winner) in enumerate([(1, "red"), (6, "draw"), (1, "red")], start=1):
        episode = load_episode(tmp_path / f"game_round{number}.npz")
        assert (episode.num_steps, episode.metadata["winner"]) == (steps, winner)
        meta = episode.metadata
        assert (meta["round"], meta["rounds"], meta["seed"]) == (number, 3, 3 + number)
    # round 3: the arrow key drove and ENTER fired
    red_0 = load_episode(tmp_path / "game_round3.npz").agent_index("red_0")
    np.testing.assert_array_equal(load_episode(tmp_path / "game_round3.npz").actions[0, red_0], [1.0, 0.0, 1.0])
    assert sorted(p.name for p in tmp_path.glob("game*")) == [f"game_round{n}.npz" for n in (1, 2, 3)]


def test_r_begins_a_new_match_and_esc_quits_with_the_tally(scripted, duel_map, tmp_path, capsys):
    def script(window, clock):
        yield press(pygame.K_r)  # R on the start screen: nothing to restart
        assert window.flow.phase is Phase.START
        yield press(pygame.K_RETURN)
        yield []
        yield press(pygame.K_r)  # R in play: the round stops, the match begins again, paused
        yield []
        assert window.flow.phase is Phase.START and window.game.step_count == 0
        assert window.status == "RED 0 - 0 BLUE, round 1 of 3"
        yield press(pygame.K_RETURN, pygame.K_d, pygame.K_SPACE)  # match 2, round 1: red takes the base
        assert window.flow.phase is Phase.ROUND_OVER
        yield press(pygame.K_r)  # R on the banner: a new match again (no guard: R is no shoot key)
        assert window.flow.phase is Phase.START and window.status == "RED 0 - 0 BLUE, round 1 of 3"
        yield press(pygame.K_RETURN, pygame.K_d, pygame.K_SPACE)  # match 3, round 1 won
        clock.now += BANNER_GUARD_SECONDS
        yield press(pygame.K_RETURN)
        yield []
        yield press(pygame.K_ESCAPE)  # ESC in round 2 of match 3

    scripted(script)
    assert main(_pvb(duel_map, tmp_path), policy_factories={"blue": _stand_still}) == 0
    out = [line for line in capsys.readouterr().out.splitlines() if line.startswith(("round", "match"))]
    assert out == [
        "round 1 of 3: quit after 2 steps",
        "match: stopped after 0 of 3 rounds, RED 0 - 0 BLUE; R: a new match",
        "round 1 of 3, 1 step: RED wins (RED destroyed the BLUE base)",
        "match: stopped after 1 of 3 rounds, RED 1 - 0 BLUE; R: a new match",
        "round 1 of 3, 1 step: RED wins (RED destroyed the BLUE base)",
        "round 2 of 3: quit after 1 step",
        "match: stopped after 1 of 3 rounds, RED 1 - 0 BLUE",
    ]
    # every round played is kept, none written over: a match begun again records under its own name
    kept = {p.name: load_episode(p) for p in tmp_path.glob("game*")}
    assert sorted(kept) == ["game_match2_round1.npz", "game_match3_round1.npz", "game_match3_round2.npz",
                            "game_round1.npz"]
    assert [kept["game_round1.npz"].num_steps, kept["game_round1.npz"].metadata["completed"]] == [2, False]
    assert kept["game_match2_round1.npz"].metadata["winner"] == "red"
    assert kept["game_match3_round2.npz"].metadata["match"] == 3


def test_a_window_with_bots_only_does_not_wait_to_start_nor_between_rounds(scripted, tmp_path, capsys):
    def script(window, clock):
        assert window.flow.phase is Phase.PLAYING  # no start screen: no one to press ENTER
        yield from until(window, Phase.ROUND_OVER)
        yield []
        assert window.message[-1] == "next round in a moment     ESC  quit"
        clock.now += BOTS_BANNER_SECONDS
        yield []  # the banner goes by itself
        assert window.flow.phase is Phase.PLAYING
        yield from until(window, Phase.ROUND_OVER)
        clock.now += 60
        for _ in range(3):
            yield []  # the match's last banner stays for whoever watches
            assert window.decision is None
        yield press(pygame.K_ESCAPE)

    scripted(script)
    assert main(["--mode", "bvb", "--max-steps", "3", "--fps", "0", "--rounds", "2", "--seed", "1"]) == 0
    out = capsys.readouterr().out
    assert "round 2 of 2, 3 steps: a draw (time up, score RED " in out
    assert "match: a draw, RED 0 - 0 BLUE, 2 draws" in out


def test_an_invisible_window_nobody_can_press_keys_in_never_waits(capsys):
    """SDL's dummy driver with its own (empty) event queue: the whole match plays out."""
    assert main(["--mode", "pvb", "--max-steps", "2", "--fps", "0", "--seed", "1"]) == 0
    out = capsys.readouterr().out
    assert out.count(" steps: a draw (time up") == 3 and "match: a draw, RED 0 - 0 BLUE, 3 draws" in out


def test_the_speed_and_rounds_are_for_people_only_in_their_modes():
    parser = tank.play.build_parser()
    assert tank.play.HUMAN_FPS < tank.play.WATCH_FPS
    assert parser.parse_args([]).fps is None and parser.parse_args([]).rounds is None  # chosen by the mode
    assert tank.play.DEFAULT_ROUNDS == {"pvp": 3, "pvb": 3, "bvb": 1}


@pytest.mark.parametrize(("argv", "message"), [(["--rounds", "0"], "--rounds must be >= 1, got 0"),
                                               (["--fps", "-1"], "--fps must be >= 0, got -1")])
def test_bad_rounds_and_fps_are_named(argv, message, capsys):
    with pytest.raises(SystemExit):
        main(["--mode", "bvb", "--headless", *argv])
    assert message in capsys.readouterr().err


def test_every_round_s_record_target_is_checked_before_the_game(tmp_path, capsys):
    (tmp_path / "game_round2.npz").mkdir()
    with pytest.raises(SystemExit):
        main(["--mode", "bvb", "--headless", "--rounds", "3", "--record", str(tmp_path / "game.npz")])
    err = capsys.readouterr().err
    assert f"--record {tmp_path / 'game_round2.npz'}: is a directory" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["game_round2.npz"], "nothing played, nothing written"


def test_round_record_paths():
    target = tank.play.Path("/data/game.npz")
    assert round_record_path(target, 1, 1) == target
    assert round_record_path(target, 2, 3).name == "game_round2.npz"
    assert round_record_path(target, 1, 3, match=2).name == "game_match2_round1.npz"
    assert round_record_path(target, 1, 1, match=3).name == "game_match3.npz"


# ---------------------------------------------------------------------- the match and its words
def _end(winner, reason="base_destroyed", lost=None, scores=(0.0, 0.0), teams=("red", "blue")):
    return RoundEnd(winner, reason, teams, dict(zip(teams, scores)), lost or {})


@pytest.mark.parametrize(
    ("rounds", "winners", "over", "result"),
    [
        (3, ["red", "red"], True, "RED wins, RED 2 - 0 BLUE"),
        (3, ["red", "blue"], False, "stopped after 2 of 3 rounds, RED 1 - 1 BLUE"),
        (3, ["red", "blue", "blue"], True, "BLUE wins, RED 1 - 2 BLUE"),
        (3, ["draw", "red", "draw"], True, "RED wins, RED 1 - 0 BLUE, 2 draws"),
        (3, ["draw", "draw", "draw"], True, "a draw, RED 0 - 0 BLUE, 3 draws"),
        (3, ["red", "draw"], False, "stopped after 2 of 3 rounds, RED 1 - 0 BLUE, 1 draw"),
        (5, ["blue", "blue", "blue"], True, "BLUE wins, RED 0 - 3 BLUE"),
        (5, ["blue", "blue", "draw", "draw"], True, "BLUE wins, RED 0 - 2 BLUE, 2 draws"),  # red cannot catch up
        (1, ["draw"], True, "a draw, RED 0 - 0 BLUE, 1 draw"),
    ],
)
def test_the_match_ends_when_the_leader_cannot_be_caught(rounds, winners, over, result):
    match = Match(rounds, ("red", "blue"))
    for winner in winners:
        assert not match.over
        match.add(_end(winner))
    assert match.over is over and match.result() == result
    if over:
        with pytest.raises(ValueError, match="decided"):
            match.add(_end("red"))


def test_one_team_plays_every_round_and_tallies_scores():
    match = Match(2, ("red",))
    assert match.status() == "round 1 of 2"
    match.add(_end(None, "time_up", scores=(2.5,), teams=("red",)))
    assert match.status() == "scores 2.50, round 2 of 2" and not match.over
    end = _end(None, "time_up", scores=(4.0,), teams=("red",))
    match.add(end)
    assert match.result() == "2 rounds, scores 2.50, 4.00"
    assert round_banner(end, match) == ["TIME UP", "score 4.00", "MATCH: 2 rounds, scores 2.50, 4.00"]


@pytest.mark.parametrize(
    ("end", "how"),
    [
        (_end("red", lost={"blue": "base"}), "RED destroyed the BLUE base"),
        (_end("blue", "tanks_destroyed", lost={"red": "tanks"}), "BLUE destroyed every RED tank"),
        (_end("draw", lost={"red": "base", "blue": "tanks"}),
         "the RED base and every BLUE tank destroyed in the same step"),
        (_end("draw", "time_up", scores=(1.2, -0.4)), "time up, score RED 1.20 - BLUE -0.40"),
        (RoundEnd("red", "base_destroyed", ("red", "blue"), {"red": 0, "blue": 0}, {"blue": "base"}, attributed=False),
         "the BLUE base destroyed"),  # friendly fire: who shot it is not known
        (_end(None, "time_up", scores=(3.0,), teams=("red",)), ""),  # one team: the score is said beside it
    ],
)
def test_how_a_round_ended(end, how):
    assert end.how == how


def test_a_round_end_read_from_the_game(make_game):
    game = make_game(DUEL, {"spawn_jitter": 0}, blue_base={"hp": 1.0})
    red = game.tanks[0]
    assert red.team == 0
    actions = np.zeros((len(game.tanks), 3), np.float32)
    actions[:, 2] = -1.0
    actions[red.index] = (1.0, 0.0, 1.0)
    game.step(actions)
    end = RoundEnd.of({"winner": "red", "reason": "base_destroyed"}, game)
    assert end.lost == {"blue": "base"} and end.attributed and end.how == "RED destroyed the BLUE base"
    assert set(end.scores) == {"red", "blue"} and end.scores["red"] > 0


@pytest.mark.parametrize(
    ("outcome", "headline"),
    [
        ({"winner": "red", "reason": "base_destroyed"}, "RED WINS"),
        ({"winner": "draw", "reason": "tanks_destroyed"}, "DRAW"),
        ({"winner": "draw", "reason": "time_up"}, "TIME UP: DRAW"),
        ({"winner": None, "reason": "time_up"}, "TIME UP"),
        ({"winner": None, "reason": "tanks_destroyed"}, "GAME OVER"),
    ],
)
def test_round_headline(outcome, headline):
    assert round_headline(outcome) == headline


# ---------------------------------------------------------------------- the flow without a window
def test_the_control_keys_and_what_they_do_in_each_phase():
    assert [control_command(k) for k in (pygame.K_RETURN, pygame.K_KP_ENTER, pygame.K_p, pygame.K_r, pygame.K_ESCAPE)] \
        == [Command.ENTER, Command.ENTER, Command.PAUSE, Command.RESTART, Command.QUIT]
    assert all(control_command(k) is None for k in SOLO.keys() - set(SOLO.shoot)), "no move or switch key is a control"
    flow = MatchFlow(people=True, watched=True)
    flow.begin_round()
    assert flow.phase is Phase.START and flow.waiting
    assert flow.command(Command.PAUSE, 0.0) and flow.phase is Phase.START  # nothing to pause yet
    assert flow.command(Command.ENTER, 0.0) and flow.phase is Phase.PLAYING and not flow.waiting
    assert not flow.command(Command.ENTER, 0.0), "ENTER while playing is the player's shoot key"
    assert flow.command(Command.PAUSE, 0.0) and flow.phase is Phase.PAUSED and flow.waiting
    assert flow.command(Command.PAUSE, 0.0) and flow.phase is Phase.PLAYING
    flow.round_over(10.0, final=False)
    assert flow.waiting and flow.command(Command.ENTER, 10.0 + BANNER_GUARD_SECONDS / 2) and flow.decision is None
    flow.tick(1000.0)
    assert flow.decision is None, "a banner before people waits for them"
    flow.command(Command.ENTER, 10.0 + BANNER_GUARD_SECONDS)
    assert flow.decision is Decision.NEXT
    flow.begin_round()
    assert flow.phase is Phase.PLAYING and flow.decision is None, "the next round: no start screen"
    flow.round_over(0.0, final=True)
    flow.command(Command.ENTER, BANNER_GUARD_SECONDS)
    assert flow.decision is Decision.QUIT, "after the last round ENTER ends the match"
    unwatched = MatchFlow(people=True, watched=False)
    unwatched.begin_round()
    assert unwatched.phase is Phase.PLAYING and not unwatched.waiting
    unwatched.command(Command.PAUSE, 0.0)
    assert not unwatched.waiting, "an invisible window never waits"
    unwatched.round_over(0.0, final=False)
    assert unwatched.decision is Decision.NEXT
