"""Short real runs of every script on every env: TensorBoard keys, checkpoints, seeding, --help."""

import dataclasses
import importlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import tyro
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from cleanrl_marl.checkpoints import load_checkpoint
from cleanrl_marl.evaluation import evaluate_checkpoint, make_eval_env

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ["maddpg", "matd3", "m2atd3", "mastd3", "mathd3"]
MPE_ENVS = ["simple_spread", "simple_speaker_listener"]
TANK_ENVS = ["tank_scoring", "tank_battle"]
# tank: 40-step episodes through the paper's encoder (small widths); a smoke run, not training
TANK_RUN = ["--max-cycles", "40", "--buffer-size", "700", "--encoder-width", "8"]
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
    if env == "tank_battle":  # the win, draw and loss rates, against the training opponent and each bot
        assert {f"eval/{against}{rate}_rate" for against in ("", "bot_easy/", "bot_hard/")
                for rate in ("win", "draw", "loss")} <= keys
    assert "SPS" in stdout and "return(last 100 ep)" in stdout

    checkpoint_path = run_dir / f"{script}.cleanrl_model"
    checkpoint = load_checkpoint(checkpoint_path)
    assert checkpoint.info["algorithm"] == script and checkpoint.agents == agents
    assert len(checkpoint.actors) == len(agents)
    episodes = evaluate_checkpoint(checkpoint_path, eval_episodes=3, seed=1)
    assert len(episodes.team_return) == 3 and np.isfinite(episodes.team_return).all()
    # the loaded actors are the trained ones: they act like the saved state dicts in the script's Actor (one seed:
    # a seed axis of 1 on its parameters and inputs)
    module = importlib.import_module(f"cleanrl_marl.{script}")
    envs = make_eval_env(checkpoint, 2)
    obs = envs.reset(seed=0)
    for j, state in enumerate(checkpoint.info["state_dicts"]["actors"]):
        actor = module.Actor(envs.observation_sizes[j], envs.action_sizes[j], checkpoint.args["hidden_dim"],
                             envs.observation_layouts[j], checkpoint.args["encoder_width"])
        actor.load_state_dict(state)
        with torch.no_grad():
            x = torch.as_tensor(obs[j])
            torch.testing.assert_close(checkpoint.actors[j](x), actor(x[None])[0])


# charts/episodic_return of `--seed 7` TINY_RUN runs without evaluation (2 copies), recorded before the
# env layer was restructured: the restructuring must not move the MPE results.
PINNED_RETURNS = {
    ("maddpg", "simple_spread"): [-82.8722, -97.0894, -53.4027, -84.3534, -84.5392, -90.8293, -62.7309, -67.122],
    ("matd3", "simple_speaker_listener"): [-28.1175, -43.4215, -11.7588, -24.2282, -33.5912, -35.551, -40.1144, -18.6029],
    ("m2atd3", "simple_spread"): [-82.8722, -97.0894, -53.4027, -84.3534, -83.1012, -89.4799, -61.1139, -67.6681],
    ("mastd3", "simple_speaker_listener"): [-28.1175, -43.4215, -11.7588, -24.2282, -33.5912, -36.8759, -40.0024, -18.747],
}


@pytest.mark.parametrize("script, env", list(PINNED_RETURNS))
def test_first_episode_returns_are_the_ones_pinned_before_the_env_layer_changed(script, env, tmp_path):
    run_dir, _ = run_script(script, env, tmp_path, "--seed", "7", "--eval-interval", "0")
    returns = [e.value for e in scalars(run_dir).Scalars("charts/episodic_return")]
    # episodes 5-8 come after learning started (step 200): the updates are pinned too
    np.testing.assert_allclose(returns[:8], PINNED_RETURNS[script, env], rtol=0, atol=1e-3)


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


def test_checkpoints_do_not_change_the_run(tmp_path):
    """A run with --checkpoint-interval logs what the same run without it logs (docs/results.md's Fig. 6
    MASTD3 simple_spread runs are also Fig. 5's: they were made with checkpoints)."""
    def logged(folder, *extra):
        folder.mkdir()
        run_dir, _ = run_script("mastd3", "simple_spread", folder, "--seed", "3", *extra)
        events = scalars(run_dir)
        return {tag: [(e.step, e.value) for e in events.Scalars(tag)]
                for tag in events.Tags()["scalars"] if tag != "charts/SPS"}

    plain, checkpointed = logged(tmp_path / "a"), logged(tmp_path / "b", "--checkpoint-interval", "200")
    assert len(list((tmp_path / "b" / "runs").glob("*/checkpoints/step_*.cleanrl_model"))) == 3
    assert {"losses/qf1_loss", "eval/episodic_return"} <= plain.keys()
    assert checkpointed == plain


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


def test_checkpoint_loads_with_weights_only_and_pickled_objects_are_refused(tmp_path):
    run_dir, _ = run_script("matd3", "simple_spread", tmp_path, "--save-model", "--eval-interval", "0")
    path = run_dir / "matd3.cleanrl_model"
    info = torch.load(path, weights_only=True)  # plain values only: no code runs when it is read
    assert info["args"]["env"] == "simple_spread" and isinstance(info["actor_programs"][0], bytes)
    evil = tmp_path / "evil.cleanrl_model"
    torch.save({**info, "args": np.random.default_rng(0)}, evil)  # a pickled Python object
    with pytest.raises(ValueError, match="refused: the file holds pickled Python objects"):
        load_checkpoint(evil)
    torch.save({"algorithm": "matd3"}, tmp_path / "partial.cleanrl_model")
    with pytest.raises(ValueError, match="missing keys"):
        load_checkpoint(tmp_path / "partial.cleanrl_model")


def test_capture_video_writes_gifs_and_logs_them(tmp_path):
    run_dir, _ = run_script("matd3", "tank_scoring", tmp_path, "--capture-video", *TANK_RUN)
    (gif,) = sorted((run_dir / "videos").glob("*.gif"))
    from PIL import Image

    with Image.open(gif) as image:
        assert image.n_frames == 41  # the reset frame and 40 steps
        assert image.size[0] > 100
    assert "eval/video" in scalars(run_dir).Tags()["images"]


def test_tank_run_trains_on_an_edited_scenario(tmp_path):
    from tank.env import shipped_scenario

    run_dir, _ = run_script("m2atd3", "tank_scoring", tmp_path, "--scenario", str(shipped_scenario("duel.xlsx")),
                            "--save-model", *TANK_RUN)
    checkpoint = load_checkpoint(run_dir / "m2atd3.cleanrl_model")
    assert checkpoint.agents == ["red_0"]  # the duel map has one red tank: the networks adapted
