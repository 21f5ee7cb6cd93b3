"""MASTD3's candidate Q-values: the script's plain formula against a definition by hand, and the fast form
(cleanrl_marl/mastd3_fast.py) against the plain formula, on the same tensors."""

from functools import partial

import numpy as np
import pytest
import torch

from cleanrl_marl import mastd3, mastd3_fast

OBS_SIZES, ACTION_SIZES = [3, 11], [3, 5]  # heterogeneous, like speaker-listener
# every comparison here is of two orders of the same sums, made in float64 (conftest's float64): to float64 rounding
pytestmark = pytest.mark.usefixtures("float64")
close = partial(torch.testing.assert_close, rtol=1e-10, atol=1e-10)


def joint_candidates(target_actions, own_candidates, action_slices):
    """The straightforward candidate sets A'_i: (n, B, K, joint_action), agent i's part replaced."""
    k = own_candidates[0].shape[0]  # candidate-major: agent i's (K, B, action_i)
    joint = target_actions[None, :, None, :].repeat(len(action_slices), 1, k, 1)
    for i, s in enumerate(action_slices):
        joint[i, :, :, s] = own_candidates[i].transpose(0, 1)
    return joint


def by_hand_candidate_q(critics, obs, joint):
    """The critics on each state repeated K times, state-major: the definition of the candidates' Q-values."""
    n, batch, k, action_size = joint.shape
    repeated = obs[:, None, :].expand(-1, k, -1).reshape(batch * k, -1)
    return critics(repeated, joint.reshape(n, batch * k, action_size)).view(n, batch, k)


def setup(batch=9, k=6, seed=0):
    torch.manual_seed(seed)
    critics = mastd3.Critics(2, OBS_SIZES, sum(ACTION_SIZES), hidden_dim=8)
    obs = torch.randn(batch, sum(OBS_SIZES))
    target_actions = torch.rand(batch, sum(ACTION_SIZES)) * 2 - 1
    slices = mastd3.slices_of(ACTION_SIZES)
    own = mastd3.candidate_actions(target_actions, slices, k, noise=0.2, noise_clip=0.5)
    return critics, obs, target_actions, slices, own


def test_plain_candidate_q_values_are_the_critics_on_each_state_with_each_joint_candidate():
    critics, obs, target_actions, slices, own = setup()
    with torch.no_grad():
        by_hand = by_hand_candidate_q(critics, obs, joint_candidates(target_actions, own, slices))
        plain = mastd3.candidate_q_values(critics, obs, target_actions, own, slices)
        one = critics(obs, joint_candidates(target_actions, own, slices)[:, :, 2])  # candidate 2 alone
    assert plain.shape == (2, 9, 6)
    close(plain, by_hand)
    close(plain[:, :, 2], one)


def test_fast_candidate_q_values_equal_the_plain_formula():
    critics, obs, target_actions, slices, own = setup()
    with torch.no_grad():
        plain = mastd3.candidate_q_values(critics, obs, target_actions, own, slices)
        # one candidate per chunk, 4 per chunk (a ragged last chunk of 2), everything in one chunk
        for chunk_rows in (1, 36, 2048):
            fast = mastd3_fast.candidate_q_values(critics, obs, target_actions, own, slices, chunk_rows=chunk_rows)
            close(fast, plain)  # the same sums, grouped differently


@pytest.mark.parametrize("candidate_q_values", [mastd3.candidate_q_values, mastd3_fast.candidate_q_values])
def test_candidate_q_values_use_each_agents_own_candidates_and_the_others_target_actions(candidate_q_values):
    critics, obs, target_actions, slices, own = setup()
    changed = [own[0].clone(), own[1] + 0.3]  # move only agent 1's candidates
    with torch.no_grad():
        before = candidate_q_values(critics, obs, target_actions, own, slices)
        after = candidate_q_values(critics, obs, target_actions, changed, slices)
    assert torch.equal(before[0], after[0]), "agent 0's candidates hold agent 1 at its target action"
    assert not torch.allclose(before[1], after[1])


def test_candidate_actions_draw_one_gaussian_block_per_agent_in_agent_order():
    target_actions = torch.rand(4, sum(ACTION_SIZES)) * 2 - 1
    slices = mastd3.slices_of(ACTION_SIZES)
    torch.manual_seed(3)
    own = mastd3.candidate_actions(target_actions, slices, 5, noise=0.2, noise_clip=0.5)
    torch.manual_seed(3)
    for i, s in enumerate(slices):
        noise = (torch.randn(4, 5, ACTION_SIZES[i]) * 0.2).clamp(-0.5, 0.5)
        expected = (target_actions[:, None, s] + noise).clamp(-1.0, 1.0)
        assert own[i].shape == (5, 4, ACTION_SIZES[i])  # candidate-major
        assert torch.equal(own[i], expected.transpose(0, 1))


def test_fast_target_equals_plain_target_with_the_same_noise():
    critics_1, obs, target_actions, slices, own = setup(batch=16, k=50)
    critics_2 = mastd3.Critics(2, OBS_SIZES, sum(ACTION_SIZES), hidden_dim=8)
    rewards, terminations = torch.randn(2, 16), (torch.rand(2, 16) < 0.2).to(torch.get_default_dtype())
    with torch.no_grad():
        plain, fast = [mastd3.mastd3_target(rewards, terminations, q(critics_1, obs, target_actions, own, slices),
                                            q(critics_2, obs, target_actions, own, slices), 0.95, beta=2.0)
                       for q in (mastd3.candidate_q_values, mastd3_fast.candidate_q_values)]
    close(fast, plain)


def test_update_with_the_plain_target_moves_the_critics_as_the_fast_one():
    """`--no-fast-target` runs the plain formula: the same update, to rounding."""
    from tests.test_updates import flat, make_batch, make_nets

    moved = []
    for fast in (True, False):
        args, nets = make_nets(mastd3)
        args.fast_target = fast
        before = flat([nets.qf1, nets.qf2])
        torch.manual_seed(5)  # the same candidate noise
        mastd3.update(make_batch(1), nets, mastd3.slices_of(OBS_SIZES), mastd3.slices_of(ACTION_SIZES), args, 1)
        moved.append(flat([nets.qf1, nets.qf2]) - before)
    assert moved[0].abs().max() > 0
    torch.testing.assert_close(moved[0], moved[1], rtol=0, atol=1e-8)  # through Adam's division (conftest's float64)


def test_fast_candidate_q_values_at_the_benchmark_sizes():
    """simple_spread's sizes (3 agents, observations 18, actions 5), hidden 64, K = 50, several chunks."""
    torch.manual_seed(1)
    critics = mastd3.Critics(3, [18] * 3, 15, hidden_dim=64)
    obs, target_actions = torch.randn(100, 54), torch.rand(100, 15) * 2 - 1
    slices = mastd3.slices_of([5] * 3)
    own = mastd3.candidate_actions(target_actions, slices, 50, noise=0.2, noise_clip=0.5)
    with torch.no_grad():
        plain = mastd3.candidate_q_values(critics, obs, target_actions, own, slices)
        fast = mastd3_fast.candidate_q_values(critics, obs, target_actions, own, slices, chunk_rows=700)  # 7 a chunk
    close(fast, plain)


def test_fast_candidate_q_values_equal_the_plain_formula_on_tank_critics():
    """Tank: each state's observations go through the encoder once, in both forms."""
    from cleanrl_marl.envs import make_env

    envs = make_env("tank_scoring", num_envs=3)
    obs = torch.as_tensor(np.concatenate(envs.reset(seed=0), 1)).to(torch.get_default_dtype())
    torch.manual_seed(2)
    critics = mastd3.Critics(envs.num_agents, envs.observation_sizes, sum(envs.action_sizes), hidden_dim=16,
                             layout=envs.observation_layouts[0], encoder_width=8)
    target_actions = torch.rand(3, sum(envs.action_sizes)) * 2 - 1
    slices = mastd3.slices_of(envs.action_sizes)
    own = mastd3.candidate_actions(target_actions, slices, 5, noise=0.2, noise_clip=0.5)
    with torch.no_grad():
        plain = mastd3.candidate_q_values(critics, obs, target_actions, own, slices)
        fast = mastd3_fast.candidate_q_values(critics, obs, target_actions, own, slices)
        by_hand = by_hand_candidate_q(critics, obs, joint_candidates(target_actions, own, slices))
    close(plain, by_hand)
    close(fast, plain)
