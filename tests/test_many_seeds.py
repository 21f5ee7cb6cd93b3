"""--num-seeds K: K independent runs trained in one process, every network, buffer and env copy stacked on a
seed axis. Each seed must be the run it is alone: the same env copies, batches, initial weights, noise and
updates (docs/matd3.md#many-seeds)."""

import importlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from cleanrl_marl.buffers import ReplayBuffer, SeedReplayBuffers, StoredObservations, encoder_inputs, slices_of
from cleanrl_marl.checkpoints import OneSeed, load_checkpoint
from cleanrl_marl.envs import EpisodeStats, make_env
from cleanrl_marl.opponents import FrozenOpponentEnv, ScheduledOpponentEnv
from tests.test_opponents import write_team
from tests.test_scripts import TANK_RUN, TINY_RUN
from tests.test_updates import OBS_SIZES, critics_of, make_batch, make_nets, update_arguments

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ["maddpg", "matd3", "m2atd3", "mastd3", "mathd3"]
MODULES = [importlib.import_module(f"cleanrl_marl.{script}") for script in SCRIPTS]
name_of = lambda module: module.__name__.split(".")[-1]
cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device here")


def generators(seeds):
    return [torch.Generator().manual_seed(seed) for seed in seeds]


# --- Whole runs: seed 8 of `--num-seeds 3 --seed 7` against `--seed 8` alone ---

# the tiny run with more updates (20, not 8): the losses are logged twice (every 10th update from the first)
RUN = [*TINY_RUN]
RUN[RUN.index("--train-frequency") + 1] = "20"
# Why a tolerance: each seed goes through the operations of its run alone, but on stacked tensors: batched matrix
# products, grouped convolutions (tank) and the stacked gradient norms of the clipping, which a kernel may block,
# vectorise and so sum in another order than for one seed. Each such operation then rounds differently by a few
# float32 ulps (2^-24 of a value); through the 20 updates and 600 steps of a tiny run that stays far below 1e-4 of
# a value. A seed that is not its run alone (another seed's batch, noise or weights) is off by whole units.
RTOL = ATOL = 1e-4


def train(script, env, folder, *extra):
    """Run `script` in `folder`; {seed: its run folder}."""
    folder.mkdir()
    command = [sys.executable, str(ROOT / "cleanrl_marl" / f"{script}.py"), "--env", env, *RUN, "--save-model",
               *(TANK_RUN if env.startswith("tank") else []), *extra]
    result = subprocess.run(command, cwd=folder, capture_output=True, text=True, timeout=600,
                            env={**os.environ, "SDL_VIDEODRIVER": "dummy"})
    assert result.returncode == 0, result.stderr[-3000:]
    run_dirs = {int(p.name.split("__")[2]): p for p in (folder / "runs").iterdir()}
    assert all(p.name.startswith(f"{env}__{script}__") for p in run_dirs.values())
    return run_dirs


def logged(run_dir):
    """{tag: (steps, values)} of the returns, lengths, losses and evaluations a run folder holds."""
    events = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    events.Reload()
    return {tag: (np.array([e.step for e in events.Scalars(tag)]), np.array([e.value for e in events.Scalars(tag)]))
            for tag in events.Tags()["scalars"] if tag.startswith(("charts/episodic_", "losses/", "eval/"))}


def assert_close_tensors(a, b):
    """The same structure (dicts, lists) of tensors, each within the tolerance."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            assert_close_tensors(a[key], b[key])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert_close_tensors(x, y)
    else:
        torch.testing.assert_close(a, b, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("script, env", [*[(script, "simple_spread") for script in SCRIPTS], ("m2atd3", "tank_battle")])
def test_a_seed_of_a_batch_logs_and_saves_what_it_does_alone(script, env, tmp_path):
    batch = train(script, env, tmp_path / "batch", "--seed", "7", "--num-seeds", "3")
    (alone,) = train(script, env, tmp_path / "alone", "--seed", "8").values()
    assert sorted(batch) == [7, 8, 9]  # a run folder per seed, named by it
    together, by_itself = logged(batch[8]), logged(alone)
    assert {"charts/episodic_return", "eval/episodic_return", "losses/qf1_loss", "losses/actor_loss"} <= set(by_itself)
    assert together.keys() == by_itself.keys()
    assert len(by_itself["losses/qf1_loss"][0]) == 2
    for tag, (steps, values) in by_itself.items():
        np.testing.assert_array_equal(together[tag][0], steps, err_msg=tag)
        np.testing.assert_allclose(together[tag][1], values, rtol=RTOL, atol=ATOL, err_msg=tag)
    # the test can fail: seed 7 of the batch, beside it, is another run
    seed_7 = logged(batch[7])
    assert not np.allclose(seed_7["charts/episodic_return"][1], by_itself["charts/episodic_return"][1], RTOL, ATOL)

    saved, saved_alone = (load_checkpoint(run_dir / f"{script}.cleanrl_model") for run_dir in (batch[8], alone))
    assert saved.args["seed"] == 8 and saved.args["num_seeds"] == 3
    assert {**saved.args, "num_seeds": 1} == saved_alone.args
    assert_close_tensors(saved.info["state_dicts"], saved_alone.info["state_dicts"])
    envs = make_env(env, 2, max_cycles=40 if env.startswith("tank") else None)
    obs = envs.reset(seed=0)
    with torch.no_grad():
        for actor, actor_alone, agent_obs in zip(saved.actors, saved_alone.actors, obs):
            torch.testing.assert_close(actor(torch.as_tensor(agent_obs)), actor_alone(torch.as_tensor(agent_obs)),
                                       rtol=RTOL, atol=ATOL)
    envs.close()


@cuda
@pytest.mark.parametrize("env", ["simple_spread", "tank_scoring"])
def test_cuda_trains_several_seeds_on_the_device(env, tmp_path):
    """--cuda with two seeds completes and logs finite values for each (the CUDA kernels are not the CPU's: no
    comparison with a CPU run)."""
    run_dirs = train("matd3", env, tmp_path / "run", "--cuda", "--seed", "3", "--num-seeds", "2")
    assert sorted(run_dirs) == [3, 4]
    for run_dir in run_dirs.values():
        values = logged(run_dir)
        assert {"charts/episodic_return", "losses/qf1_loss", "losses/actor_loss", "eval/episodic_return"} <= set(values)
        assert all(np.isfinite(v).all() for _, v in values.values())
        assert load_checkpoint(run_dir / "matd3.cleanrl_model").args["cuda"]


# --- The envs: group k of the copies is seed k's env alone ---

def step_alike(together, alone, steps, rng):
    """Reset the grouped env with seeds 7, 8, ... and each group's env alone with its seed, then step them with the
    same random actions: every output of group k equal to its env's alone."""
    seeds = [7 + k for k in range(len(alone))]
    size = alone[0].num_envs
    group = lambda k: slice(k * size, (k + 1) * size)

    def assert_groups_equal(per_agent, per_agent_alone):
        for k, own in enumerate(per_agent_alone):
            for agent, agent_alone in zip(per_agent, own):
                np.testing.assert_array_equal(agent[group(k)], agent_alone)

    obs = together.reset(seed=seeds)
    assert_groups_equal(obs, [env.reset(seed=seed) for env, seed in zip(alone, seeds)])
    assert not np.array_equal(obs[0][group(0)], obs[0][group(1)]), "the seeds start differently"
    ended = 0
    for _ in range(steps):
        actions = [rng.uniform(-1, 1, (together.num_envs, size_j)).astype(np.float32) for size_j in together.action_sizes]
        obs, rewards, terminations, truncations, infos = together.step(actions)
        outputs_alone = [env.step([a[group(k)] for a in actions]) for k, env in enumerate(alone)]
        assert_groups_equal(obs, [output[0] for output in outputs_alone])
        assert_groups_equal(infos["real_next_observations"], [output[4]["real_next_observations"]
                                                              for output in outputs_alone])
        assert_groups_equal([rewards, terminations, truncations], [output[1:4] for output in outputs_alone])
        for k, (*_, infos_alone) in enumerate(outputs_alone):
            episodes = infos["episodes"].of_copies(k * size, (k + 1) * size) if "episodes" in infos else None
            assert (episodes is None) == ("episodes" not in infos_alone)
            if episodes is not None:
                ended += 1
                for field in ("team_return", "agent_returns", "length", "copies"):
                    np.testing.assert_array_equal(getattr(episodes, field), getattr(infos_alone["episodes"], field))
                assert episodes.outcomes == infos_alone["episodes"].outcomes
    assert ended, "episodes ended (and the copies were reset) during the steps"


@pytest.mark.parametrize("env_id, kwargs, steps", [
    ("simple_spread", {}, 30), ("simple_speaker_listener", {}, 30),  # 25-step episodes: the resets too
    ("simple_spread", {"mpe_backend": "mpe2"}, 27), ("tank_scoring", {"max_cycles": 4}, 6),
])
def test_each_group_of_copies_is_the_env_of_its_seed_alone(env_id, kwargs, steps):
    together = make_env(env_id, 3 * 2, groups=3, **kwargs)
    alone = [make_env(env_id, 2, **kwargs) for _ in range(3)]
    step_alike(together, alone, steps, np.random.default_rng(0))
    for env in (together, *alone):
        env.close()


def opponents_of(envs):
    """Each copy's current opponent: a bot's difficulty, or the folder of its checkpoint pool."""
    current = [e.env if isinstance(e, ScheduledOpponentEnv) else e for e in envs._backend._envs]
    return [str(env.pool.folder) if isinstance(env, FrozenOpponentEnv) else env.bot_difficulty for env in current]


@pytest.mark.parametrize("per_group, expected", [
    (1, ["easy", "easy"]), (2, ["easy", "hard"] * 2), (3, ["easy", "hard", "easy"] * 2),
])
def test_each_group_takes_the_opponents_in_turn_as_its_run_alone(per_group, expected):
    together = make_env("tank_battle", 2 * per_group, opponent="bot:easy,bot:hard", groups=2)
    alone = make_env("tank_battle", per_group, opponent="bot:easy,bot:hard")
    assert opponents_of(together) == 2 * opponents_of(alone) == expected


def test_each_group_plays_its_own_pool_self_and_changes_stage_at_its_own_step(tmp_path):
    folders = [tmp_path / "seed_1", tmp_path / "seed_2"]
    for folder in folders:
        write_team(folder / "step_4.cleanrl_model")
    together = make_env("tank_battle", 4, opponent="pool:self", own_checkpoints=[str(f) for f in folders], groups=2)
    assert opponents_of(together) == [str(folders[0])] * 2 + [str(folders[1])] * 2
    # a curriculum's stage starts at the run's step 8 = step 4 of each of a seed's 2 copies (not of all 4)
    curriculum = "bot:easy bot:hard@8"
    together = make_env("tank_battle", 4, opponent=curriculum, max_cycles=3, groups=2)
    alone = make_env("tank_battle", 2, opponent=curriculum, max_cycles=3)
    together.reset(seed=[1, 2]), alone.reset(seed=1)
    seen = []
    for _ in range(8):
        seen.append(opponents_of(alone))
        assert opponents_of(together) == 2 * opponents_of(alone)
        together.step([np.zeros((4, 3), dtype=np.float32)] * 3), alone.step([np.zeros((2, 3), dtype=np.float32)] * 3)
    assert seen[5] == ["easy", "easy"] and seen[6] == ["hard", "hard"]  # the episode after step 4: at step 6


def test_groups_seeds_and_own_checkpoints_that_do_not_fit_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match=r"groups must divide num_envs \(5\) into equal groups, got 2"):
        make_env("simple_spread", 5, groups=2)
    with pytest.raises(ValueError, match="groups must divide num_envs"):
        make_env("tank_scoring", 4, groups=0)
    with pytest.raises(ValueError, match=r"own_checkpoints: one folder per group \(2\), got 3"):
        make_env("tank_battle", 4, opponent="bot:easy", own_checkpoints=["a", "b", "c"], groups=2)
    for env_id in ("simple_spread", "tank_scoring"):  # the batched MPE backend and the PettingZoo one
        envs = make_env(env_id, 4, groups=2)
        for seeds in ([1, 2, 3], [], 5, [5]):  # one seed per group, or None
            with pytest.raises(ValueError, match=r"reset: this env has 2 groups of copies .*give one seed per group"):
                envs.reset(seed=seeds)
        envs.reset(seed=None)
        envs.close()
        envs = make_env(env_id, 4)  # an env of one group: several seeds still split its copies (the backends)
        with pytest.raises(ValueError, match="reset: 3 seeds do not split 4 copies into equal groups"):
            envs.reset(seed=[1, 2, 3])
        with pytest.raises(ValueError, match="reset: 0 seeds do not split 4 copies"):
            envs.reset(seed=[])
        envs.close()


def test_episode_stats_of_copies_are_those_episodes_numbered_within_the_group():
    episodes = EpisodeStats(np.array([1.0, 2.0, 3.0, 4.0]), np.array([[1.0], [2.0], [3.0], [4.0]]),
                            np.array([10, 20, 30, 40]), ["a", None, "c", "d"], copies=np.array([0, 3, 4, 5]))
    group = episodes.of_copies(2, 4)
    np.testing.assert_array_equal(group.team_return, [2.0])
    np.testing.assert_array_equal(group.agent_returns, [[2.0]])
    np.testing.assert_array_equal(group.length, [20])
    assert group.outcomes == [None] and group.copies.tolist() == [1]
    last = episodes.of_copies(4, 6)
    assert last.team_return.tolist() == [3.0, 4.0] and last.outcomes == ["c", "d"] and last.copies.tolist() == [0, 1]
    assert episodes.of_copies(6, 8) is None and episodes.of_copies(1, 3) is None


# --- The buffers and the encoders' inputs: seed k's batch as its buffer alone gives it ---

def filled_buffers(env_id, steps, seeds=2, per_seed=2, capacity=24):
    """SeedReplayBuffers of a grouped env and each seed's ReplayBuffer alone, fed the same steps (random actions,
    the executed actions and real next observations, as the scripts store them); capacity small: they wrap."""
    kwargs = {"max_cycles": 3} if env_id.startswith("tank") else {}
    envs = make_env(env_id, seeds * per_seed, groups=seeds, **kwargs)
    buffers = SeedReplayBuffers.for_envs(capacity, envs, seeds, "cpu")
    alone = [ReplayBuffer.for_envs(capacity, make_env(env_id, per_seed, **kwargs), "cpu") for _ in range(seeds)]
    rng = np.random.default_rng(0)
    obs = envs.reset(seed=list(range(seeds)))
    for _ in range(steps):
        actions = [rng.uniform(-1, 1, (envs.num_envs, size)).astype(np.float32) for size in envs.action_sizes]
        next_obs, rewards, terminations, truncations, infos = envs.step(actions)
        transition = (np.concatenate(obs, 1), np.concatenate(infos["real_next_observations"], 1),
                      np.concatenate(infos["executed_actions"], 1), rewards, terminations,
                      np.all(terminations | truncations, axis=1))
        buffers.add(*transition)
        for k, rb in enumerate(alone):
            rb.add(*(part[k * per_seed : (k + 1) * per_seed] for part in transition))
        obs = next_obs
    envs.close()
    return envs, buffers, alone


def assert_samples_equal(buffers, alone, rng_seeds, batch_size=40):
    """`buffers.sample` with the generators of `rng_seeds` against each seed's buffer alone sampled with its own."""
    batch = buffers.sample(batch_size, [np.random.default_rng(seed) for seed in rng_seeds])
    per_seed = [rb.sample(batch_size, np.random.default_rng(seed)) for rb, seed in zip(alone, rng_seeds)]
    for part, parts_alone in zip(batch, zip(*per_seed)):
        pieces = part if isinstance(part, StoredObservations) else (part,)
        pieces_alone = [p if isinstance(p, StoredObservations) else (p,) for p in parts_alone]
        for j, piece in enumerate(pieces):
            assert piece.shape[0] == len(rng_seeds)  # the seed axis first
            for k in range(len(rng_seeds)):
                assert torch.equal(piece[k], pieces_alone[k][j])
    return batch


@pytest.mark.parametrize("env_id, steps", [("simple_speaker_listener", 30), ("tank_scoring", 16)])
def test_seed_buffers_sample_each_seed_as_its_buffer_alone_with_its_generator(env_id, steps):
    envs, buffers, alone = filled_buffers(env_id, steps)
    assert buffers.size == buffers.capacity == 24 and all(rb.size == rb.capacity == 24 for rb in alone)  # wrapped
    batch = assert_samples_equal(buffers, alone, [5, 6])
    obs, _, _, rewards, _ = batch
    assert rewards.shape == (2, envs.num_agents, 40)
    assert isinstance(obs, StoredObservations) == env_id.startswith("tank")
    first = obs.dense if isinstance(obs, StoredObservations) else obs
    assert not torch.equal(first[0], first[1]), "the seeds' batches differ"


def test_seed_buffers_given_one_step_for_every_seed_hold_it_in_each_seeds_buffer():
    """`add_to_every_seed` (the recorded games of --demonstrations): every seed's buffer as the one buffer given it."""
    buffers = SeedReplayBuffers.for_envs(10, make_env("simple_spread", 6, groups=3), 3, "cpu")
    alone = ReplayBuffer.for_envs(10, make_env("simple_spread", 2), "cpu")
    rng = np.random.default_rng(0)
    for step in range(7):
        transition = (rng.normal(size=(2, 54)).astype(np.float32), rng.normal(size=(2, 54)).astype(np.float32),
                      rng.uniform(-1, 1, (2, 15)).astype(np.float32), rng.normal(size=(2, 3)), np.zeros((2, 3)),
                      np.array([step == 3, False]))
        buffers.add_to_every_seed(*transition)
        alone.add(*transition)
    assert buffers.size == alone.size == 10
    assert_samples_equal(buffers, [alone] * 3, [1, 2, 3], batch_size=30)


def test_encoder_inputs_of_two_seeds_are_each_seeds_alone_side_by_side():
    """Tank: each seed's unit features on the seed axis, its image channels in its own block of the channel axis
    (the grouped convolutions' layout), from the buffers' bytes and from flat rows alike."""
    from cleanrl_marl import matd3

    envs, buffers, _ = filled_buffers("tank_scoring", 8)
    layout, slices = envs.observation_layouts[0], slices_of(envs.observation_sizes)
    channels = layout.image_shape[0]
    encoder = matd3.Encoder(generators([0, 1]), layout.n_features, layout.image_shape, width=8)
    obs = buffers.sample(6, [np.random.default_rng(1), np.random.default_rng(2)])[0]
    rows = torch.stack([StoredObservations(d, b).joint_rows() for d, b in zip(obs.dense, obs.binary)])
    for batch, seed_batch in ((obs, lambda k: StoredObservations(obs.dense[k : k + 1], obs.binary[k : k + 1])),
                              (rows, lambda k: rows[k : k + 1])):
        agent_inputs, (units, images) = encoder_inputs(batch, slices, encoder)
        assert units.shape[:3] == (2, 3, 6) and images.shape[:3] == (3, 6, 2 * channels)
        for k in range(2):
            agent_alone, (units_alone, images_alone) = encoder_inputs(seed_batch(k), slices, encoder)
            assert torch.equal(units[k], units_alone[0])
            assert torch.equal(images[:, :, k * channels : (k + 1) * channels], images_alone)
            for (agent_units, agent_images), (units_j, images_j) in zip(agent_inputs, agent_alone):
                assert torch.equal(agent_units[k], units_j[0])
                assert torch.equal(agent_images[:, k * channels : (k + 1) * channels], images_j)


# --- The networks: seed k's weights, outputs, gradient clipping and updates as its networks alone ---

@pytest.mark.parametrize("script", MODULES, ids=name_of)
def test_stacked_layers_draw_each_seeds_weights_as_torch_s_layers_draw_them(script):
    seeds = [3, 4, 5]
    linear, conv = script.SeedLinear(generators(seeds), 6, 4), script.SeedConv2d(generators(seeds), 2, 5, 3, 2)
    agents = script.AgentsLinear(generators(seeds), 3, 6, 4)
    for k, seed in enumerate(seeds):
        torch.manual_seed(seed)
        expected = torch.nn.Linear(6, 4)
        assert torch.equal(linear.weight[k], expected.weight.T) and torch.equal(linear.bias[k, 0], expected.bias)
        torch.manual_seed(seed)
        expected = torch.nn.Conv2d(2, 5, kernel_size=3, stride=2)
        assert torch.equal(conv.weight[k], expected.weight) and torch.equal(conv.bias[k], expected.bias)
        one = script.AgentsLinear(generators([seed]), 3, 6, 4)
        assert torch.equal(agents.weight[k], one.weight[0]) and torch.equal(agents.bias[k], one.bias[0])
        # one seed's stack as the scripts drew it from torch's global generator before the seed axis
        torch.manual_seed(seed)
        bound = 1 / np.sqrt(6)
        assert torch.equal(one.weight[0], torch.empty(3, 6, 4).uniform_(-bound, bound))
        assert torch.equal(one.bias[0], torch.empty(3, 1, 4).uniform_(-bound, bound))
    assert not torch.equal(linear.weight[0], linear.weight[1])
    with torch.no_grad():  # and they compute each seed's layer
        x = torch.randn(3, 7, 6)
        torch.testing.assert_close(linear(x)[1], x[1] @ linear.weight[1] + linear.bias[1])
        images = torch.randn(7, 3 * 2, 9, 9)  # each seed's 2 channels side by side
        torch.testing.assert_close(conv(images)[:, 5:10], torch.nn.functional.conv2d(
            images[:, 2:4], conv.weight[1], conv.bias[1], stride=2))


def tank_networks(script, seeds, envs):
    layout, sizes = envs.observation_layouts[0], envs.observation_sizes
    actor = script.Actor(sizes[0], envs.action_sizes[0], 16, layout, 8, generators(seeds))
    critics = script.Critics(envs.num_agents, sizes, sum(envs.action_sizes), 16, layout, 8, generators(seeds))
    return actor, critics


@pytest.fixture(scope="module")
def tank_envs():
    envs = make_env("tank_scoring", 2)
    yield envs
    envs.close()


@pytest.mark.parametrize("script", MODULES, ids=name_of)
def test_seed_k_of_stacked_networks_is_its_networks_alone(script, tank_envs):
    """Initial weights (seed k's generator, in the order its run alone draws them) and outputs, MPE and tank;
    OneSeed(network, k) is seed k's network with the inputs and outputs of one without a seed axis."""
    seeds = [7, 8, 9]
    mpe_actor = lambda s: script.Actor(OBS_SIZES[1], 5, 8, generators=generators(s))
    mpe_critics = lambda s: script.Critics(2, OBS_SIZES, 8, 8, generators=generators(s))
    stacked = [mpe_actor(seeds), mpe_critics(seeds), *tank_networks(script, seeds, tank_envs)]
    alone = [mpe_actor([8]), mpe_critics([8]), *tank_networks(script, [8], tank_envs)]
    for together, one in zip(stacked, alone):
        assert together.state_dict().keys() == one.state_dict().keys()
        for name, value in together.state_dict().items():
            assert torch.equal(value[1:2], one.state_dict()[name]), name
    g = torch.Generator().manual_seed(0)
    tank_obs = (torch.rand(3, 5, sum(tank_envs.observation_sizes), generator=g) < 0.2).float()
    inputs = [(torch.randn(3, 5, OBS_SIZES[1], generator=g),),
              (torch.randn(3, 5, sum(OBS_SIZES), generator=g), torch.randn(3, 2, 5, 8, generator=g)),
              (tank_obs[..., : tank_envs.observation_sizes[0]],),
              (tank_obs, torch.randn(3, 3, 5, sum(tank_envs.action_sizes), generator=g))]
    with torch.no_grad():
        for together, one, x in zip(stacked, alone, inputs):
            out = together(*x)
            torch.testing.assert_close(out[1:2], one(*(t[1:2] for t in x)))
            for k in range(3):  # OneSeed: seed k's network without the seed axis
                torch.testing.assert_close(OneSeed(together, k)(*(t[k] for t in x)), out[k])
            assert not torch.allclose(out[0], out[1])


def test_one_seed_is_a_copy_of_its_seed_s_parameters():
    from cleanrl_marl import matd3

    actor = matd3.Actor(3, 2, 8, generators=generators([1, 2]))
    one = OneSeed(actor, 1)
    assert all(p.shape[0] == 1 for p in one.module.parameters())
    x = torch.randn(4, 3)
    with torch.no_grad():
        before = one(x)
        for p in actor.parameters():
            p.add_(1.0)  # the stacked network trains on: the exported seed keeps its weights
        assert torch.equal(one(x), before)


@pytest.mark.parametrize("script", MODULES, ids=name_of)
def test_clipping_per_network_is_torch_s_clipping_of_each_network(script):
    """Hand-made gradients: network (seed 0) and (seed 1, agent 0) above the max norm, the others below."""
    g = torch.Generator().manual_seed(0)
    for network_dims, shape in ((1, (2,)), (2, (2, 3))):
        params = [torch.zeros(*shape, 4, 5, requires_grad=True), torch.zeros(*shape, 1, 5, requires_grad=True)]
        scales = torch.tensor([10.0, 1e-2]) if network_dims == 1 else torch.tensor([[1e-2, 1e-3, 1e-2], [10.0, 1e-2, 1e-3]])
        for p in params:
            p.grad = torch.randn(p.shape, generator=g) * scales.view(*shape, 1, 1)
        one_by_one = []
        for index in np.ndindex(*shape):  # each network alone, through torch's own clipping
            alone = [torch.zeros(p.shape[network_dims:], requires_grad=True) for p in params]
            for a, p in zip(alone, params):
                a.grad = p.grad[index].clone()
            norm = torch.nn.utils.clip_grad_norm_(alone, 0.5)
            one_by_one.append((index, norm, [a.grad for a in alone]))
        script.clip_grad_norm_per_network(params, 0.5, network_dims)
        clipped = 0
        for index, norm, grads in one_by_one:
            clipped += bool(norm > 0.5)
            for p, grad in zip(params, grads):
                torch.testing.assert_close(p.grad[index], grad)
        assert 0 < clipped < len(one_by_one)


@pytest.mark.parametrize("script", MODULES, ids=name_of)
def test_seed_noise_is_each_seeds_own_stream(script):
    noise = generators([7, 8])
    first, second = script.seed_noise(noise, (3, 4), "cpu"), script.seed_noise(noise, (2,), "cpu")
    alone = torch.Generator().manual_seed(8)
    assert first.shape == (2, 3, 4) and torch.equal(first[1], torch.randn((3, 4), generator=alone))
    assert torch.equal(second[1], torch.randn((2,), generator=alone))  # the stream goes on
    assert torch.equal(first[0], torch.randn((3, 4), generator=torch.Generator().manual_seed(7)))


@pytest.mark.parametrize("script", MODULES, ids=name_of)
def test_updates_of_a_seed_among_others_are_its_updates_alone(script, float64):
    """Three updates (critics each time, actors and targets at 0 and 2) of seeds [3, 4] and of seed 4 alone, on
    seed 4's batches with seed 4's noise: the same parameters, losses and values (float64, the fixture: only
    summation order may differ, and Adam's division of a gradient by its own size can bring that up to 1e-8)."""
    args, nets = make_nets(script, seeds=[3, 4])
    _, nets_alone = make_nets(script, seeds=[4])
    slices = script.slices_of(OBS_SIZES), script.slices_of([3, 5])
    for update_index in range(3):
        batch = make_batch(update_index)
        metrics = script.update(batch, nets, *slices, args, *update_arguments(script, update_index, [3, 4]))
        metrics_alone = script.update(tuple(part[1:2] for part in batch), nets_alone, *slices, args,
                                      *update_arguments(script, update_index, [4]))
        assert metrics.keys() == metrics_alone.keys() and "qf1_loss" in metrics
        for key, value in metrics.items():
            torch.testing.assert_close(value[1:2], metrics_alone[key], rtol=0, atol=1e-8)
    modules = lambda n: [*n.actors, *n.target_actors, *critics_of(script, n), *critics_of(script, n, targets=True)]
    moved = False
    for module, module_alone, fresh in zip(modules(nets), modules(nets_alone), modules(make_nets(script, seeds=[4])[1])):
        for p, p_alone, p_fresh in zip(module.parameters(), module_alone.parameters(), fresh.parameters()):
            torch.testing.assert_close(p[1:2], p_alone, rtol=0, atol=1e-8)
            moved |= not torch.equal(p_alone, p_fresh)
    assert moved
