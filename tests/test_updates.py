"""The five scripts' update functions: policy delay, which parameters move, losses per seed and agent, the tank
networks. The networks carry two seeds (the seed axis of --num-seeds), so every check also runs across it."""

import copy
import inspect

import numpy as np
import pytest
import torch

from cleanrl_marl import m2atd3, maddpg, mastd3, matd3, mathd3

OBS_SIZES, ACTION_SIZES = [3, 11], [3, 5]  # heterogeneous, like speaker-listener
SEEDS = [0, 1]  # the networks' seed axis


SCRIPTS = [maddpg, matd3, m2atd3, mastd3, mathd3]


def critic_names(script) -> list[str]:
    """The script's critic sets as `Networks` names them: MADDPG one, MATHD3 three, the others twins."""
    return {maddpg: ["qf"], mathd3: ["qf1", "qf2", "qf3"]}.get(script, ["qf1", "qf2"])


def generators(seeds=SEEDS, offset=0):
    return [torch.Generator().manual_seed(offset + seed) for seed in seeds]


def make_nets(script, optimizer=lambda params: torch.optim.Adam(params, lr=1e-2), seeds=SEEDS):
    args = script.Args(batch_size=16, hidden_dim=8)
    if hasattr(args, "num_candidates"):
        args.num_candidates = 4
    n = len(OBS_SIZES)
    joint_obs, joint_act = sum(OBS_SIZES), sum(ACTION_SIZES)
    weights = generators(seeds)  # each seed's networks drawn in turn from its own generator, as the scripts do
    actors = [script.Actor(o, a, 8, generators=weights) for o, a in zip(OBS_SIZES, ACTION_SIZES)]
    critics = {name: script.Critics(n, OBS_SIZES, joint_act, 8, generators=weights) for name in critic_names(script)}
    critics.update({f"{name}_target": copy.deepcopy(critic) for name, critic in list(critics.items())})
    q_optimizer = optimizer([p for name in critic_names(script) for p in critics[name].parameters()])
    actor_optimizer = optimizer([p for a in actors for p in a.parameters()])
    return args, script.Networks(actors=actors, target_actors=copy.deepcopy(actors), **critics,
                                 actor_optimizer=actor_optimizer, q_optimizer=q_optimizer)


def critics_of(script, nets, targets=False) -> list:
    return [getattr(nets, name + ("_target" if targets else "")) for name in critic_names(script)]


def update_arguments(script, update_index, seeds=SEEDS) -> tuple:
    """What `update` takes after `args`: the update's index (where there is a policy delay: MADDPG has none) and
    the seeds' noise generators (where the update draws noise), the same for the same index."""
    parameters = inspect.signature(script.update).parameters
    return (*((update_index,) if "update_index" in parameters else ()),
            *((generators(seeds, offset=100 * (update_index + 1)),) if "generators" in parameters else ()))


def update(script, nets, args, update_index, batch=None):
    return script.update(make_batch(update_index) if batch is None else batch, nets, script.slices_of(OBS_SIZES),
                         script.slices_of(ACTION_SIZES), args, *update_arguments(script, update_index))


def make_batch(seed=0, batch=16, seeds=len(SEEDS)):
    """A sampled batch as `SeedReplayBuffers.sample` gives it: (seeds, B, ...), rewards (seeds, n_agents, B)."""
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(seeds, batch, sum(OBS_SIZES), generator=g)
    next_obs = torch.randn(seeds, batch, sum(OBS_SIZES), generator=g)
    actions = torch.rand(seeds, batch, sum(ACTION_SIZES), generator=g) * 2 - 1
    rewards = torch.randn(seeds, len(OBS_SIZES), batch, generator=g)
    terminations = torch.zeros(seeds, len(OBS_SIZES), batch)
    return obs, next_obs, actions, rewards, terminations


def flat(modules):
    return torch.cat([p.detach().flatten().clone() for m in modules for p in m.parameters()])


@pytest.mark.parametrize("script", [matd3, m2atd3, mastd3, mathd3])
def test_policy_delay_actors_and_targets_change_only_every_dth_update(script):
    args, nets = make_nets(script)
    args.policy_frequency = 3
    critics, targets = critics_of(script, nets), critics_of(script, nets, targets=True)
    for update_index in range(7):
        before_actor, before_targets = flat(nets.actors), flat(nets.target_actors + targets)
        before_critics = [flat([critic]) for critic in critics]
        metrics = update(script, nets, args, update_index)
        actor_moved = not torch.equal(before_actor, flat(nets.actors))
        targets_moved = not torch.equal(before_targets, flat(nets.target_actors + targets))
        assert all(not torch.equal(b, flat([c])) for b, c in zip(before_critics, critics)), "every critic, every call"
        assert actor_moved == (update_index % 3 == 0)
        assert targets_moved == (update_index % 3 == 0)
        assert ("actor_loss" in metrics) == (update_index % 3 == 0)
        assert metrics["qf1_loss"].shape == (2, 2)  # (seeds, agents)
        if script is mathd3:
            assert metrics["qf3_loss"].shape == (2, 2)
        if "actor_loss" in metrics:
            assert metrics["actor_loss"].shape == (2, 2)


def test_maddpg_updates_actor_critic_and_targets_every_call():
    args, nets = make_nets(maddpg)
    for update_index in range(3):
        modules = [nets.actors, nets.target_actors, [nets.qf], [nets.qf_target]]
        before = [flat(m) for m in modules]
        update(maddpg, nets, args, update_index)
        assert all(not torch.equal(b, flat(m)) for b, m in zip(before, modules))


@pytest.mark.parametrize("script", SCRIPTS)
def test_actor_update_moves_each_actor_only_through_its_own_critic(script):
    """Agent 0's actor loss must not depend on agent 1's critic: scrambling critic 1 (of both seeds) leaves actor 0's
    step; nor seed 0's on seed 1's: scrambling seed 1's critic of agent 0 leaves seed 0's actors' steps."""
    # plain SGD: Adam's first step amplifies float rounding of near-zero gradients
    sgd = lambda params: torch.optim.SGD(params, lr=1e-2)
    args, nets = make_nets(script, optimizer=sgd)
    _, nets_b = make_nets(script, optimizer=sgd)
    followed = critics_of(script, nets_b)[0]  # the critic set the actors follow (qf, or qf1)
    with torch.no_grad():  # scramble agent 1's critic (both seeds) in copy b
        for layer in (followed.fc1, followed.fc2, followed.fc3):
            layer.weight[:, 1].normal_()
    batch = make_batch(3)
    update(script, nets, args, 0, batch)
    update(script, nets_b, args, 0, batch)
    for k in range(len(SEEDS)):
        assert torch.allclose(seed_params(nets.actors[0], k), seed_params(nets_b.actors[0], k), atol=1e-6)
        assert not torch.allclose(seed_params(nets.actors[1], k), seed_params(nets_b.actors[1], k))

    args, nets = make_nets(script, optimizer=sgd)
    _, nets_c = make_nets(script, optimizer=sgd)
    followed = critics_of(script, nets_c)[0]
    with torch.no_grad():  # scramble seed 1's critic of agent 0 in copy c
        for layer in (followed.fc1, followed.fc2, followed.fc3):
            layer.weight[1, 0].normal_()
    update(script, nets, args, 0, batch)
    update(script, nets_c, args, 0, batch)
    for actor, actor_c in zip(nets.actors, nets_c.actors):
        assert torch.equal(seed_params(actor, 0), seed_params(actor_c, 0))
    assert not torch.allclose(seed_params(nets.actors[0], 1), seed_params(nets_c.actors[0], 1))


def seed_params(module, k):
    """Seed k's parameters of a network with a seed axis, flat."""
    return torch.cat([p.detach()[k].flatten() for p in module.parameters()])


def test_tank_encoder_reads_units_and_image_from_the_layout_slices():
    """The encoder's unit MLP sees exactly the layout's features and its CNN exactly the layout's image."""
    from cleanrl_marl.envs import make_env

    envs = make_env("tank_battle", num_envs=2)
    obs = envs.reset(seed=0)
    layout = envs.observation_layouts[0]
    features, image = layout.split(obs[0])
    encoder = matd3.Encoder(generators([0]), layout.n_features, layout.image_shape, width=8)
    assert encoder.output_size == 16
    joint = torch.as_tensor(np.concatenate(obs, 1))[None]  # a seed axis of 1
    actor_input = joint[..., :envs.observation_sizes[0]]  # a strided slice of the joint row, as the actors get it
    with torch.no_grad():
        out = encoder(actor_input)
        expected_units = encoder.units(torch.as_tensor(features.reshape(1, 2, -1)))
        expected_image = encoder.image(torch.as_tensor(image))  # (B, seeds * C, H, W) with one seed
    assert out.shape == (1, 2, 16)
    torch.testing.assert_close(out, torch.cat([expected_units, expected_image], -1))
    assert image.sum() > 0 and (image[:, 2] > 0).any(), "the own tank shows in the friendly-units channel"


def test_tank_critics_encode_every_tank_with_one_encoder_and_see_every_action():
    from cleanrl_marl.envs import make_env

    envs = make_env("tank_scoring", num_envs=2)
    obs = envs.reset(seed=0)
    critics = matd3.Critics(3, envs.observation_sizes, 9, hidden_dim=16, layout=envs.observation_layouts[0],
                            encoder_width=8, generators=generators([0]))
    joint = torch.as_tensor(np.concatenate(obs, 1))[None]
    with torch.no_grad():
        features = critics.encode(joint)
        per_tank = [critics.encoder(torch.as_tensor(o)[None]) for o in obs]
        torch.testing.assert_close(features, torch.cat(per_tank, -1))
        actions = torch.zeros(1, 3, 2, 9)
        base = critics(joint, actions)
        actions[..., 8] = 1.0  # the last tank's shoot action changes every agent's Q
        assert (critics(joint, actions) != base).all()
    assert base.shape == (1, 3, 2)


@pytest.mark.parametrize("script", SCRIPTS)
def test_actor_regularization_pulls_pre_tanh_outputs_toward_zero(script):
    """With a flat critic (zero heads) only openai/maddpg's penalty moves the actors, toward smaller pre-tanh outputs."""
    sgd = lambda params: torch.optim.SGD(params, lr=0.1)
    for weight in (0.0, 1e-1):
        args, nets = make_nets(script, optimizer=sgd)
        args.actor_regularization, args.policy_frequency = weight, 1
        with torch.no_grad():
            for critic in critics_of(script, nets):
                for layer in (critic.fc1, critic.fc2, critic.fc3):
                    layer.weight.zero_(), layer.bias.zero_()
        obs = make_batch(0)[0]
        before = [actor.pre_activation(obs[..., s]).abs().mean((1, 2))  # per seed
                  for actor, s in zip(nets.actors, script.slices_of(OBS_SIZES))]
        actor_before = flat(nets.actors)
        update(script, nets, args, 0, make_batch(0))
        after = [actor.pre_activation(obs[..., s]).abs().mean((1, 2))
                 for actor, s in zip(nets.actors, script.slices_of(OBS_SIZES))]
        if weight == 0.0:
            assert torch.equal(actor_before, flat(nets.actors)), "a flat critic gives the actors no gradient"
        else:
            assert all((a < b).all() for a, b in zip(after, before))
