"""Short real runs of every script on every env: TensorBoard keys, checkpoints, seeding, --help."""

import dataclasses
import importlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import tyro
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from cleanrl_marl.evaluation import evaluate_checkpoint, load_checkpoint

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ["maddpg", "matd3", "m2atd3", "mastd3"]
MPE_ENVS = ["simple_spread", "simple_speaker_listener"]
TANK_ENVS = ["tank_scoring", "tank_battle"]
# tank: 40-step episodes and a small MLP on the flat observation; a smoke run, not training
TANK_RUN = ["--max-cycles", "40", "--buffer-size", "700"]
TINY_RUN = [
    "--total-timesteps", "600", "--learning-starts", "200", "--batch-size", "32", "--buffer-size", "1000",
    "--train-frequency", "50", "--eval-interval", "400", "--eval-episodes", "2", "--num-envs", "2",
    "--log-interval", "300", "--hidden-dim", "16",
]
EXPECTED_KEYS = {
    "charts/episodic_return", "charts/episodic_length", "charts/SPS",
    "losses/qf1_loss", "losses/qf1_values", "losses/actor_loss", "eval/episodic_return",
}


def run_script(script, env, tmp_path, *extra):
    command = [sys.executable, str(ROOT / "cleanrl_marl" / f"{script}.py"), "--env", env, *TINY_RUN, *extra]
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300,
                            env={**os.environ, "SDL_VIDEODRIVER": "dummy"})
    assert result.returncode == 0, result.stderr[-3000:]
    (run_dir,) = [p for p in (tmp_path / "runs").iterdir() if p.name.startswith(f"{env}__{script}__")]
    return run_dir, result.stdout


def scalars(run_dir):
    accumulator = EventAccumulator(str(run_dir), size_guidance={"scalars": 0, "tensors": 0})
    accumulator.Reload()
    return accumulator


AGENTS = {
    "simple_spread": ["agent_0", "agent_1", "agent_2"], "simple_speaker_listener": ["speaker_0", "listener_0"],
    "tank_scoring": ["red_0", "red_1", "red_2"], "tank_battle": ["red_0", "red_1", "red_2"],
}


@pytest.mark.parametrize("env", MPE_ENVS + TANK_ENVS)
@pytest.mark.parametrize("script", SCRIPTS)
def test_smoke_run_logs_expected_keys_and_saves_loadable_checkpoint(script, env, tmp_path):
    run_dir, stdout = run_script(script, env, tmp_path, "--save-model", *(TANK_RUN if env in TANK_ENVS else []))
    events = scalars(run_dir)
    keys = set(events.Tags()["scalars"])
    assert EXPECTED_KEYS <= keys, EXPECTED_KEYS - keys
    agents = AGENTS[env]
    assert {f"charts/episodic_return/{a}" for a in agents} <= keys
    assert {f"losses/qf1_loss/{a}" for a in agents} <= keys
    assert any("hyperparameters" in tag for tag in events.Tags()["tensors"])
    returns = [e.value for e in events.Scalars("charts/episodic_return")]
    assert all(np.isfinite(returns))
    if env in MPE_ENVS:
        assert len(returns) == 600 // 25 // 2  # 2 copies end together
    assert "SPS" in stdout and "return(last 100 ep)" in stdout

    checkpoint_path = run_dir / f"{script}.cleanrl_model"
    checkpoint, actors = load_checkpoint(checkpoint_path)
    assert checkpoint["algorithm"] == script and checkpoint["agents"] == agents
    assert len(actors) == len(agents)
    episode_returns = evaluate_checkpoint(checkpoint_path, eval_episodes=3, seed=1)
    assert len(episode_returns) == 3 and all(np.isfinite(episode_returns))


@pytest.mark.parametrize("num_envs", ["1", "2"])
def test_same_seed_same_first_episodes_different_seed_different(num_envs, tmp_path):
    def episode_returns(seed, folder):
        folder.mkdir()
        run_dir, _ = run_script("m2atd3", "simple_spread", folder, "--seed", str(seed), "--eval-interval", "0",
                                "--num-envs", num_envs)
        return [e.value for e in scalars(run_dir).Scalars("charts/episodic_return")]

    first, again = episode_returns(7, tmp_path / "a"), episode_returns(7, tmp_path / "b")
    other = episode_returns(8, tmp_path / "c")
    assert len(first) == 600 // 25 // int(num_envs)
    assert first == again  # includes episodes after learning started (step 200 of 600)
    assert first != other


@pytest.mark.parametrize("script", SCRIPTS)
def test_help_documents_every_argument(script, capsys):
    module = importlib.import_module(f"cleanrl_marl.{script}")
    with pytest.raises(SystemExit):
        tyro.cli(module.Args, args=["--help"])
    help_text = capsys.readouterr().out
    for field in dataclasses.fields(module.Args):
        flag = "--" + field.name.replace("_", "-")
        assert flag in help_text, flag
    # every field has a docstring (tyro shows it); a field without one shows only its type
    source = Path(module.__file__).read_text()
    args_source = source[source.index("class Args"):source.index("class Actor")]
    for field in dataclasses.fields(module.Args):
        line = next(l for l in args_source.splitlines() if l.strip().startswith(f"{field.name}:"))
        following = args_source.splitlines()[args_source.splitlines().index(line) + 1].strip()
        assert following.startswith('"""'), f"{script}.Args.{field.name} has no docstring"


@pytest.mark.parametrize("bad", [["--batch-size", "0"], ["--batch-size", "-5"], ["--num-envs", "0"]])
def test_non_positive_sizes_are_clear_errors(bad, tmp_path):
    command = [sys.executable, str(ROOT / "cleanrl_marl" / "matd3.py"), *bad]
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert result.returncode != 0
    assert f"{bad[0]} must be positive" in result.stderr


def test_wrong_env_id_is_a_clear_error(tmp_path):
    command = [sys.executable, str(ROOT / "cleanrl_marl" / "m2atd3.py"), "--env", "simple_sprad"]
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert result.returncode != 0 and "unknown env id 'simple_sprad'" in result.stderr
    assert not (tmp_path / "runs").exists(), "a failed start leaves no half-written run folder"
