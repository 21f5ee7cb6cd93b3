"""A game in a window is recorded by default (each round its own file, in the games folder); ``--no-record``
and headless runs record nothing unless ``--record`` names a file."""

from __future__ import annotations

from datetime import datetime

import pytest

import tank.play
from tank.play import build_parser, default_record_path, main
from tank.recording import load_episode

# SDL's dummy driver: a window nobody presses keys in plays the whole match out (test_play_loop.py)
WINDOWED = ["--mode", "pvb", "--max-steps", "2", "--fps", "0", "--seed", "1"]


@pytest.fixture
def games(tmp_path, monkeypatch):
    folder = tmp_path / "games"  # not there yet: the first recorded game makes it
    monkeypatch.setenv("TANK_GAMES_DIR", str(folder))
    return folder


def test_a_match_in_a_window_records_every_round_by_default(games, capsys):
    assert main([*WINDOWED, "--rounds", "2", "--record-state"]) == 0
    files = sorted(games.iterdir())
    assert [file.name[len("YYYY-MM-DD_HH-MM-SS"):] for file in files] == ["_pvb_round1.npz", "_pvb_round2.npz"]
    datetime.strptime(files[0].name[: len("YYYY-MM-DD_HH-MM-SS")], "%Y-%m-%d_%H-%M-%S")
    episodes = [load_episode(file) for file in files]
    assert [episode.metadata["round"] for episode in episodes] == [1, 2]
    assert all(episode.num_steps == 2 and episode.states is not None for episode in episodes)
    assert f"to {files[1]}" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [[*WINDOWED, "--no-record"], ["--mode", "bvb", "--headless", "--max-steps", "2"]])
def test_no_record_and_headless_games_record_nothing(games, argv):
    assert main(argv) == 0
    assert not games.exists()


def test_no_record_with_a_record_file_is_refused(games, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([*WINDOWED, "--no-record", "--record", str(tmp_path / "game.npz")])
    assert exit_info.value.code == 2
    assert "--no-record and --record FILE: choose one" in capsys.readouterr().err


def test_a_default_name_never_takes_a_kept_record(games, monkeypatch):
    class Frozen(datetime):
        @classmethod
        def now(cls, tz=None):
            return datetime(2026, 12, 24, 1, 52, 7)

    monkeypatch.setattr(tank.play, "datetime", Frozen)
    options = build_parser().parse_args(["--mode", "pvp"])  # 3 rounds
    first = default_record_path(build_parser(), options)
    assert first == games / "2026-12-24_01-52-07_pvp.npz"
    (games / "2026-12-24_01-52-07_pvp_round3.npz").write_bytes(b"kept")
    assert default_record_path(build_parser(), options) == games / "2026-12-24_01-52-07_pvp_2.npz"


def test_a_games_folder_that_cannot_be_made_is_a_one_line_error(tmp_path, monkeypatch, capsys):
    (tmp_path / "file").write_text("")
    monkeypatch.setenv("TANK_GAMES_DIR", str(tmp_path / "file" / "games"))
    with pytest.raises(SystemExit):
        main(WINDOWED)
    err = capsys.readouterr().err.strip().splitlines()
    assert "cannot make the games folder" in err[-1] and "--no-record" in err[-1]
