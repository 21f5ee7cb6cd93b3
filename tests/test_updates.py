"""The scripts' update functions: policy delay, which parameters move, losses per agent."""

import copy

import numpy as np
import pytest
import torch

from cleanrl_marl import m2atd3, maddpg, mastd3, matd3

OBS_SIZES, ACTION_SIZES = [3, 11], [3, 5]  # heterogeneous, like speaker-listener


def make_nets(script, twin: bool):
    torch.manual_seed(0)
    args = script.Args(batch_size=16, hidden_dim=8)
    if hasattr(args, "num_candidates"):
        args.num_candidates = 4
    n = len(OBS_SIZES)
    joint_obs, joint_act = sum(OBS_SIZES), sum(ACTION_SIZES)
    actors = [script.Actor(o, a, 8) for o, a in zip(OBS_SIZES, ACTION_SIZES)]
    target_actors = copy.deepcopy(actors)
    critics = [script.Critics(n, joint_obs, joint_act, 8) for _ in range(2 if twin else 1)]
    target_critics = copy.deepcopy(critics)
    q_optimizer = torch.optim.Adam([p for c in critics for p in c.parameters()], lr=1e-2)
    actor_optimizer = torch.optim.Adam([p for a in actors for p in a.parameters()], lr=1e-2)
    nets = (actors, target_actors, *critics, *target_critics)
    return args, nets, (actor_optimizer, q_optimizer)


def make_batch(seed=0, batch=16):
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(batch, sum(OBS_SIZES), generator=g)
    next_obs = torch.randn(batch, sum(OBS_SIZES), generator=g)
    actions = torch.rand(batch, sum(ACTION_SIZES), generator=g) * 2 - 1
    rewards = torch.randn(len(OBS_SIZES), batch, generator=g)
    terminations = torch.zeros(len(OBS_SIZES), batch)
    return obs, next_obs, actions, rewards, terminations


def flat(modules):
    return torch.cat([p.detach().flatten().clone() for m in modules for p in m.parameters()])


@pytest.mark.parametrize("script", [matd3, m2atd3, mastd3])
def test_policy_delay_actors_and_targets_change_only_every_dth_update(script):
    args, nets, optimizers = make_nets(script, twin=True)
    args.policy_frequency = 3
    actors, target_actors, qf1, qf2, qf1_target, qf2_target = nets
    obs_slices, action_slices = script.slices_of(OBS_SIZES), script.slices_of(ACTION_SIZES)
    for update_index in range(7):
        before_actor, before_targets = flat(actors), flat(target_actors + [qf1_target, qf2_target])
        before_critic = flat([qf1, qf2])
        metrics = script.update(make_batch(update_index), nets, optimizers, obs_slices, action_slices, args, update_index)
        actor_moved = not torch.equal(before_actor, flat(actors))
        targets_moved = not torch.equal(before_targets, flat(target_actors + [qf1_target, qf2_target]))
        assert not torch.equal(before_critic, flat([qf1, qf2])), "critics update every call"
        assert actor_moved == (update_index % 3 == 0)
        assert targets_moved == (update_index % 3 == 0)
        assert ("actor_loss" in metrics) == (update_index % 3 == 0)
        assert metrics["qf1_loss"].shape == (2,)


def test_maddpg_updates_actor_critic_and_targets_every_call():
    args, nets, optimizers = make_nets(maddpg, twin=False)
    actors, target_actors, qf, qf_target = nets
    for update_index in range(3):
        before = [flat(actors), flat(target_actors), flat([qf]), flat([qf_target])]
        maddpg.update(make_batch(update_index), nets, optimizers, maddpg.slices_of(OBS_SIZES),
                      maddpg.slices_of(ACTION_SIZES), args, update_index)
        after = [flat(actors), flat(target_actors), flat([qf]), flat([qf_target])]
        assert all(not torch.equal(b, a) for b, a in zip(before, after))


def test_actor_update_moves_each_actor_only_through_its_own_critic():
    """Agent 0's actor loss must not depend on agent 1's critic: zeroing critic 1 leaves actor 0's step."""
    args, nets, _ = make_nets(matd3, twin=True)
    obs_slices, action_slices = matd3.slices_of(OBS_SIZES), matd3.slices_of(ACTION_SIZES)
    nets_b = copy.deepcopy(nets)

    def sgd(nets):  # plain SGD: Adam's first step amplifies float rounding of near-zero gradients
        return (torch.optim.SGD([p for a in nets[0] for p in a.parameters()], lr=1e-2),
                torch.optim.SGD(list(nets[2].parameters()) + list(nets[3].parameters()), lr=1e-2))

    optimizers, optimizers_b = sgd(nets), sgd(nets_b)
    with torch.no_grad():  # scramble agent 1's critic in copy b
        for layer in (nets_b[2].fc1, nets_b[2].fc2, nets_b[2].fc3):
            layer.weight[1].normal_()
    batch = make_batch(3)
    matd3.update(batch, nets, optimizers, obs_slices, action_slices, args, 0)
    matd3.update(batch, nets_b, optimizers_b, obs_slices, action_slices, args, 0)
    assert torch.allclose(flat([nets[0][0]]), flat([nets_b[0][0]]), atol=1e-6)
    assert not torch.allclose(flat([nets[0][1]]), flat([nets_b[0][1]]))


def test_replay_buffer_wraps_around_and_samples_agent_first():
    rb = matd3.ReplayBuffer(5, joint_obs_size=2, joint_action_size=1, n_agents=3, device="cpu")
    for start in range(0, 8, 2):
        rows = np.arange(start, start + 2, dtype=np.float32)
        rb.add(np.stack([rows, rows], 1), np.stack([rows, rows], 1) + 100, rows[:, None],
               np.repeat(rows[:, None], 3, 1), np.zeros((2, 3)))
    assert rb.size == 5
    assert sorted(rb.obs[:, 0].tolist()) == [3.0, 4.0, 5.0, 6.0, 7.0]
    obs, next_obs, actions, rewards, terminations = rb.sample(64, np.random.default_rng(0))
    assert rewards.shape == (3, 64) and terminations.shape == (3, 64)
    torch.testing.assert_close(next_obs[:, 0], obs[:, 0] + 100)
    torch.testing.assert_close(rewards[0], obs[:, 0])
