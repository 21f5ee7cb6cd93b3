"""The tank update's fast layout (`encoder_inputs`, the cut image, frozen heads) against the plain formula, and --cuda."""

import inspect
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from cleanrl_marl import m2atd3, maddpg, mastd3, matd3, mathd3
from cleanrl_marl.buffers import ReplayBuffer, StoredObservations, encoder_inputs, slices_of
from cleanrl_marl.envs import make_env

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = [maddpg, matd3, m2atd3, mastd3, mathd3]
cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device here")


@pytest.fixture(scope="module")
def envs():
    return make_env("tank_scoring", num_envs=2)


def generators(seeds):
    return [torch.Generator().manual_seed(seed) for seed in seeds]


def tank_obs(envs, batch=6, seed=0, seeds=1):
    """Binary tank-like observations (seeds, B, joint_obs): random unit features, 0/1 images (20% ones)."""
    g = torch.Generator().manual_seed(seed)
    obs = (torch.rand(seeds, batch, sum(envs.observation_sizes), generator=g) < 0.2).to(torch.get_default_dtype())
    n_features = envs.observation_layouts[0].n_features
    for s in matd3.slices_of(envs.observation_sizes):
        obs[..., s.start : s.start + n_features] = torch.randn(seeds, batch, n_features, generator=g)
    return obs


def stored(envs, flat):
    """Flat tank rows (seeds, B, joint_obs) as the buffers' `sample` gives them: each seed's packed and made bytes
    by the buffer's own code (the unit features in `flat`'s dtype), stacked."""
    rb = ReplayBuffer.for_envs(flat.shape[1], envs, "cpu")
    per_seed = [rb.stored_observations(*rb.pack(rows.cpu().numpy())) for rows in flat]
    return StoredObservations(torch.stack([o.dense for o in per_seed]).to(flat.dtype),
                              torch.stack([o.binary for o in per_seed]))


def joint_rows(observations):
    """`StoredObservations.joint_rows` of each seed, (seeds, B, joint_obs)."""
    return torch.stack([StoredObservations(*parts).joint_rows() for parts in zip(*observations)])


def plain_encoding(encoder, obs):
    """The paper's encoder on flat observations (seeds, B, obs), the whole image reshaped (each seed's channels side
    by side, as the grouped convolutions take them): the formula, no views or cuts."""
    channels, height, width = encoder.image_shape
    image = obs[..., encoder.n_features :].reshape(*obs.shape[:2], channels, height, width)
    image = image.transpose(0, 1).flatten(1, 2)  # (B, seeds * C, H, W)
    return torch.cat([encoder.units(obs[..., : encoder.n_features]), encoder.image(image)], -1)


def test_the_cnn_output_does_not_depend_on_the_image_part_the_encoder_cuts(envs, float64):
    layout = envs.observation_layouts[0]
    encoder = matd3.Encoder(generators([0, 1]), layout.n_features, layout.image_shape, width=8)
    seen, (channels, side, _) = encoder.seen_side, layout.image_shape
    assert seen == 22 and side == 25
    obs = tank_obs(envs, seeds=2)[..., : envs.observation_sizes[0]].contiguous()  # (seeds, B, obs)
    image = obs[..., layout.n_features :].view(2, -1, channels, side, side)
    changed, last_seen = obs.clone(), obs.clone()
    changed[..., layout.n_features :].view(2, -1, channels, side, side)[..., seen:, :] = 1 - image[..., seen:, :]
    changed[..., layout.n_features :].view(2, -1, channels, side, side)[..., :, seen:] = 1 - image[..., :, seen:]
    last_seen[1, :, layout.n_features :].view(-1, channels, side, side)[:, :, seen - 1, seen - 1] += 1.0
    with torch.no_grad():
        assert torch.equal(plain_encoding(encoder, changed), plain_encoding(encoder, obs))
        assert not torch.equal(plain_encoding(encoder, last_seen)[1], plain_encoding(encoder, obs)[1])
        assert torch.equal(plain_encoding(encoder, last_seen)[0], plain_encoding(encoder, obs)[0])  # seed 1's only
        # the cut view: the same numbers; with several seeds the cut images are copied side by side and convolved
        # by another kernel than the whole ones (float64, the fixture: the same products, another order), with
        # one seed they are the very same ones
        torch.testing.assert_close(encoder(obs), plain_encoding(encoder, obs), rtol=1e-12, atol=1e-12)
        one_seed = matd3.Encoder(generators([0]), layout.n_features, layout.image_shape, width=8)
        assert torch.equal(one_seed(obs[:1]), plain_encoding(one_seed, obs[:1]))


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda s: s.__name__.split(".")[-1])
def test_encoder_inputs_give_the_plain_encodings(script, envs, float64):
    layout, sizes = envs.observation_layouts[0], envs.observation_sizes
    critics = script.Critics(3, sizes, 9, hidden_dim=16, layout=layout, encoder_width=8, generators=generators([0, 1]))
    actors = [script.Actor(sizes[j], 3, 16, layout, 8, generators([j, 10 + j])) for j in range(3)]
    obs = tank_obs(envs, seeds=2)
    slices = script.slices_of(sizes)
    agent_inputs, critic_input = encoder_inputs(obs, slices, critics.encoder)
    units, images = critic_input
    # (tanks, B, seeds * channels, H, W), channels-last
    assert images.shape == (3, 6, 2 * 6, 22, 22) and images[0].is_contiguous(memory_format=torch.channels_last)
    with torch.no_grad():
        per_tank = [plain_encoding(critics.encoder, obs[..., s]) for s in slices]
        assert units.dtype == torch.float64
        # float64 (the fixture): a few hundred products per output, summed in another order
        torch.testing.assert_close(critics.encode(critic_input), torch.cat(per_tank, -1), rtol=1e-12, atol=1e-12)
        torch.testing.assert_close(critics.encode(obs), torch.cat(per_tank, -1), rtol=1e-12, atol=1e-12)
        for actor, agent_input, s in zip(actors, agent_inputs, slices):
            torch.testing.assert_close(actor(agent_input), actor(obs[..., s]), rtol=1e-12, atol=1e-12)


def test_encoder_inputs_of_the_buffers_bytes_are_those_of_the_flat_rows(envs):
    layout, slices = envs.observation_layouts[0], slices_of(envs.observation_sizes)
    encoder = matd3.Encoder(generators([0, 1]), layout.n_features, layout.image_shape, width=8)
    flat = tank_obs(envs, seeds=2)
    as_stored = stored(envs, flat)
    assert isinstance(as_stored, StoredObservations) and torch.equal(joint_rows(as_stored), flat)
    (agent_bytes, (units_bytes, images_bytes)) = encoder_inputs(as_stored, slices, encoder)
    (agent_rows, (units_rows, images_rows)) = encoder_inputs(flat, slices, encoder)
    assert torch.equal(units_bytes, units_rows) and torch.equal(images_bytes, images_rows)
    assert images_bytes.dtype == torch.float32 and images_bytes[1].is_contiguous(memory_format=torch.channels_last)
    for (units_j, image_j), (units_k, image_k) in zip(agent_bytes, agent_rows):
        assert torch.equal(units_j, units_k) and torch.equal(image_j, image_k)


def test_encoder_inputs_of_mpe_are_the_batch_itself():
    obs = torch.randn(2, 4, 14)  # (seeds, B, joint_obs)
    slices = slices_of([3, 11])
    agent_inputs, critic_input = encoder_inputs(obs, slices, torch.nn.Identity())
    assert critic_input is obs
    assert [a.data_ptr() for a in agent_inputs] == [obs[..., s].data_ptr() for s in slices]
    assert all(torch.equal(a, obs[..., s]) for a, s in zip(agent_inputs, slices))


def tank_learner(script, envs, device="cpu"):
    sys.path.insert(0, str(ROOT / "benchmark"))
    import tank_training_speed

    torch.manual_seed(0)
    args, nets = tank_training_speed.build_learner(script, envs)
    args.hidden_dim, args.batch_size = 16, 8
    for name in vars(nets):
        value = getattr(nets, name)
        if isinstance(value, list):
            for module in value:
                module.to(device)
        elif isinstance(value, torch.nn.Module):
            value.to(device)
    return args, nets


def tank_batch(envs, device="cpu", batch=8):
    """A batch of one seed as the buffers' `sample` gives it: the observations as `StoredObservations`."""
    g = torch.Generator().manual_seed(1)
    observations = [stored(envs, tank_obs(envs, batch, seed=seed)) for seed in (2, 3)]
    return (*[StoredObservations(*(part.to(device) for part in o)) for o in observations],
            *(t.to(device) for t in (torch.rand(1, batch, 9, generator=g) * 2 - 1,
                                     torch.randn(1, 3, batch, generator=g), torch.zeros(1, 3, batch))))


def counted(script, index):
    """What the update takes after `args`: its index, for the scripts with a policy delay (MADDPG's update takes
    none), and the one seed's noise generator (seed 5) where the update draws noise."""
    parameters = inspect.signature(script.update).parameters
    return (*((index,) if "update_index" in parameters else ()),
            *((generators([5]),) if "generators" in parameters else ()))


def parameters(nets):
    return [p.detach().cpu().clone() for name in vars(nets) for module in
            (getattr(nets, name) if isinstance(getattr(nets, name), list) else [getattr(nets, name)])
            if isinstance(module, torch.nn.Module) for p in module.parameters()]


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda s: s.__name__.split(".")[-1])
def test_the_tank_update_is_the_plain_update_up_to_rounding(script, envs, monkeypatch, float64):
    """Two updates (critics, then critics + actors) with the fast layout against the plain one: the flat batch
    straight into every encoder, as before. Same seed, same noise (`counted`'s generators): parameters equal to
    float rounding."""
    results = []
    for fast in (True, False):
        args, nets = tank_learner(script, envs)
        if not fast:  # every network reads the flat rows, as MPE's do
            monkeypatch.setattr(script, "encoder_inputs", lambda obs, slices, encoder: (
                [joint_rows(obs)[..., s] for s in slices], joint_rows(obs)))
        slices = script.slices_of(envs.observation_sizes), script.slices_of(envs.action_sizes)
        for index in (1, 0):
            script.update(tank_batch(envs), nets, *slices, args, *counted(script, index))
        monkeypatch.undo()
        results.append(parameters(nets))
        assert all(p.requires_grad for name in ("qf", "qf1") if hasattr(nets, name)
                   for p in getattr(nets, name).parameters()), "the critic is trainable again after the actor step"
    moved = parameters(tank_learner(script, envs)[1])
    assert any(not torch.equal(a, b) for a, b in zip(results[0], moved))
    assert results[0][0].dtype == torch.float64
    for fast, plain in zip(*results):  # float64 (the fixture): a wrong input to any network moves them by ~lr
        torch.testing.assert_close(fast, plain, rtol=0, atol=1e-8)


def test_frozen_critic_heads_give_the_actors_the_same_gradient():
    """The actor step with the critic's weights frozen: the actors' gradients unchanged, bit for bit (MPE shapes)."""
    grads = []
    for freeze in (True, False):
        torch.manual_seed(0)
        critics = matd3.Critics(2, [3, 11], 8, hidden_dim=8)
        actors = [matd3.Actor(3, 3, 8), matd3.Actor(11, 5, 8)]
        obs = torch.randn(1, 16, 14)
        actions = torch.cat([a(obs[..., s]) for a, s in zip(actors, matd3.slices_of([3, 11]))], -1)
        critics.requires_grad_(not freeze)
        critics(obs, actions.unsqueeze(1).expand(-1, 2, -1, -1)).sum().backward()
        grads.append([p.grad.clone() for a in actors for p in a.parameters()])
        assert all((p.grad is None) == freeze for p in critics.parameters())
    assert all(torch.equal(a, b) for a, b in zip(*grads))


@cuda
@pytest.mark.parametrize("script", SCRIPTS, ids=lambda s: s.__name__.split(".")[-1])
def test_cuda_update_runs_on_the_device_and_learns_what_the_cpu_does(script, envs):
    results = []
    for device in ("cuda", "cpu"):
        args, nets = tank_learner(script, envs, device)
        args.policy_noise = 0.0  # the devices draw different noise: compare the noise-free update
        slices = script.slices_of(envs.observation_sizes), script.slices_of(envs.action_sizes)
        for index in (1, 0):
            metrics = script.update(tank_batch(envs, device), nets, *slices, args, *counted(script, index))
        assert all(value.device.type == device for value in metrics.values())
        results.append(parameters(nets))
    for on_gpu, on_cpu in zip(*results):
        torch.testing.assert_close(on_gpu, on_cpu, rtol=1e-3, atol=1e-4)


@cuda
def test_cuda_run_trains_on_the_device(tmp_path):
    command = [sys.executable, str(ROOT / "cleanrl_marl" / "matd3.py"), "--env", "tank_scoring", "--cuda",
               "--total-timesteps", "400", "--learning-starts", "200", "--batch-size", "32", "--buffer-size", "1000",
               "--train-frequency", "40", "--eval-interval", "0", "--save-model"]
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]


@pytest.mark.skipif(torch.cuda.is_available(), reason="CUDA is available here")
def test_cuda_without_a_device_is_a_clear_error(tmp_path):
    command = [sys.executable, str(ROOT / "cleanrl_marl" / "matd3.py"), "--cuda", "--total-timesteps", "100"]
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert result.returncode != 0 and "--cuda: torch sees no CUDA device" in result.stderr
    assert not (tmp_path / "runs").exists()
