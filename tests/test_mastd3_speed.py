"""MASTD3's fast candidate target against the straightforward one, on the same tensors."""

import torch

from cleanrl_marl import mastd3

OBS_SIZES, ACTION_SIZES = [3, 11], [3, 5]  # heterogeneous, like speaker-listener


def joint_candidates(target_actions, own_candidates, action_slices):
    """The straightforward candidate sets A'_i: (n, B, K, joint_action), agent i's part replaced."""
    k = own_candidates[0].shape[0]  # candidate-major: agent i's (K, B, action_i)
    joint = target_actions[None, :, None, :].repeat(len(action_slices), 1, k, 1)
    for i, s in enumerate(action_slices):
        joint[i, :, :, s] = own_candidates[i].transpose(0, 1)
    return joint


def plain_candidate_q(critics, obs, joint):
    """`heads` on each state repeated K times: the definition candidates_forward must equal."""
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


def test_candidates_forward_equals_heads_on_repeated_joint_candidates():
    critics, obs, target_actions, slices, own = setup()
    with torch.no_grad():
        plain = plain_candidate_q(critics, obs, joint_candidates(target_actions, own, slices))
        # one candidate per chunk, 4 per chunk (a ragged last chunk of 2), everything in one chunk
        for chunk_rows in (1, 36, 2048):
            fast = critics.candidates_forward(critics.encode(obs), target_actions, own, slices, chunk_rows=chunk_rows)
            torch.testing.assert_close(fast, plain)  # float32 tolerances: the same sums, grouped differently


def test_candidates_forward_uses_each_agents_own_candidates_and_the_others_target_actions():
    critics, obs, target_actions, slices, own = setup()
    changed = [own[0].clone(), own[1] + 0.3]  # move only agent 1's candidates
    with torch.no_grad():
        before = critics.candidates_forward(obs, target_actions, own, slices)
        after = critics.candidates_forward(obs, target_actions, changed, slices)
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


def test_fast_target_equals_straightforward_target_with_the_same_noise():
    critics_1, obs, target_actions, slices, own = setup(batch=16, k=50)
    critics_2 = mastd3.Critics(2, OBS_SIZES, sum(ACTION_SIZES), hidden_dim=8)
    rewards, terminations = torch.randn(2, 16), (torch.rand(2, 16) < 0.2).float()
    joint = joint_candidates(target_actions, own, slices)
    with torch.no_grad():
        plain = mastd3.mastd3_target(rewards, terminations, plain_candidate_q(critics_1, obs, joint),
                                     plain_candidate_q(critics_2, obs, joint), 0.95, beta=2.0)
        fast = mastd3.mastd3_target(
            rewards, terminations, critics_1.candidates_forward(obs, target_actions, own, slices),
            critics_2.candidates_forward(obs, target_actions, own, slices), 0.95, beta=2.0)
    torch.testing.assert_close(fast, plain)


def test_candidates_forward_at_the_benchmark_sizes():
    """simple_spread's sizes (3 agents, observations 18, actions 5), hidden 64, K = 50, several chunks."""
    torch.manual_seed(1)
    critics = mastd3.Critics(3, [18] * 3, 15, hidden_dim=64)
    obs, target_actions = torch.randn(100, 54), torch.rand(100, 15) * 2 - 1
    slices = mastd3.slices_of([5] * 3)
    own = mastd3.candidate_actions(target_actions, slices, 50, noise=0.2, noise_clip=0.5)
    with torch.no_grad():
        plain = plain_candidate_q(critics, obs, joint_candidates(target_actions, own, slices))
        fast = critics.candidates_forward(obs, target_actions, own, slices, chunk_rows=700)  # 7 candidates a chunk
    torch.testing.assert_close(fast, plain)
