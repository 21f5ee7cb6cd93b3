"""The target computations of the five scripts, on hand-made tensors (seeds, n_agents, B)."""

import pytest
import torch

from cleanrl_marl import m2atd3, maddpg, mastd3, matd3, mathd3

GAMMA = 0.9
# one seed, 3 agents, batch of 2
REWARDS = torch.tensor([[[1.0, 0.0], [0.5, -1.0], [2.0, 3.0]]])
TERMINATIONS = torch.tensor([[[0.0, 1.0], [0.0, 0.0], [0.0, 1.0]]])
Q1 = torch.tensor([[[10.0, 4.0], [2.0, 8.0], [6.0, 0.0]]])
Q2 = torch.tensor([[[7.0, 5.0], [3.0, 1.0], [9.0, -2.0]]])
# two seeds: seed 0 the set above, seed 1 another (critics swapped, rewards negated, other samples ended):
# a target that reduced over the seed axis, or mixed the seeds, would not give each seed its own
TWO_REWARDS = torch.cat([REWARDS, -REWARDS])
TWO_TERMINATIONS = torch.cat([TERMINATIONS, 1.0 - TERMINATIONS])
TWO_Q1, TWO_Q2 = torch.cat([Q1, Q2]), torch.cat([Q2, Q1])


def each_seed_alone(target, *tensors, **kwargs):
    """`target` on each seed's slice (a seed axis of 1), stacked again."""
    return torch.cat([target(*(t[k : k + 1] for t in tensors), **kwargs) for k in range(len(tensors[0]))])


def test_maddpg_target_bootstraps_single_critic_and_stops_at_termination():
    y = maddpg.maddpg_target(REWARDS, TERMINATIONS, Q1, GAMMA)
    expected = torch.tensor([[[1.0 + 0.9 * 10.0, 0.0], [0.5 + 0.9 * 2.0, -1.0 + 0.9 * 8.0], [2.0 + 0.9 * 6.0, 3.0]]])
    torch.testing.assert_close(y, expected)
    y = maddpg.maddpg_target(TWO_REWARDS, TWO_TERMINATIONS, TWO_Q1, GAMMA)
    torch.testing.assert_close(y[0], expected[0])
    # seed 1: -r, bootstrapped where seed 0's samples ended (agent 1's both ended)
    torch.testing.assert_close(y[1], torch.tensor([[-1.0, 0.9 * 5.0], [-0.5, 1.0], [-2.0, -3.0 + 0.9 * -2.0]]))


def test_matd3_target_uses_min_of_twins():
    y = matd3.matd3_target(REWARDS, TERMINATIONS, Q1, Q2, GAMMA)
    expected = torch.tensor([[[1.0 + 0.9 * 7.0, 0.0], [0.5 + 0.9 * 2.0, -1.0 + 0.9 * 1.0], [2.0 + 0.9 * 6.0, 3.0]]])
    torch.testing.assert_close(y, expected)
    y = matd3.matd3_target(TWO_REWARDS, TWO_TERMINATIONS, TWO_Q1, TWO_Q2, GAMMA)
    torch.testing.assert_close(y[0], expected[0])
    torch.testing.assert_close(y[1], torch.tensor([[-1.0, 0.9 * 4.0], [-0.5, 1.0], [-2.0, -3.0 + 0.9 * -2.0]]))


def test_m2atd3_alpha_one_equals_matd3():
    y = m2atd3.m2atd3_target(TWO_REWARDS, TWO_TERMINATIONS, TWO_Q1, TWO_Q2, GAMMA, alpha=1.0)
    torch.testing.assert_close(y, matd3.matd3_target(TWO_REWARDS, TWO_TERMINATIONS, TWO_Q1, TWO_Q2, GAMMA))


def test_m2atd3_alpha_zero_equals_mean_of_every_agents_critic_one():
    y = m2atd3.m2atd3_target(REWARDS, TERMINATIONS, Q1, Q2, GAMMA, alpha=0.0)
    q_avg = torch.tensor([(10.0 + 2.0 + 6.0) / 3, (4.0 + 8.0 + 0.0) / 3])
    expected = REWARDS + GAMMA * (1 - TERMINATIONS) * q_avg
    torch.testing.assert_close(y, expected)


def test_m2atd3_averages_the_agents_critics_of_each_seed_only():
    y = m2atd3.m2atd3_target(TWO_REWARDS, TWO_TERMINATIONS, TWO_Q1, TWO_Q2, GAMMA, alpha=0.0)
    seed_1_avg = torch.tensor([(7.0 + 3.0 + 9.0) / 3, (5.0 + 1.0 - 2.0) / 3])  # seed 1's critic one is Q2
    torch.testing.assert_close(y[1], -REWARDS[0] + GAMMA * TERMINATIONS[0] * seed_1_avg)
    mixed = m2atd3.m2atd3_target(TWO_REWARDS, TWO_TERMINATIONS, TWO_Q1, TWO_Q2, GAMMA, alpha=0.3)
    torch.testing.assert_close(mixed, each_seed_alone(m2atd3.m2atd3_target, TWO_REWARDS, TWO_TERMINATIONS, TWO_Q1,
                                                      TWO_Q2, gamma=GAMMA, alpha=0.3))


def test_m2atd3_half_alpha_mixes_both():
    y = m2atd3.m2atd3_target(REWARDS, TERMINATIONS, Q1, Q2, GAMMA, alpha=0.5)
    # agent 1, sample 0: min(2, 3) = 2, Q_avg = 6
    torch.testing.assert_close(y[0, 1, 0], torch.tensor(0.5 + 0.9 * (0.5 * 2.0 + 0.5 * 6.0)))


def test_mastd3_large_beta_tends_to_max_over_candidates():
    torch.manual_seed(0)
    q1, q2 = torch.randn(2, 3, 4, 50), torch.randn(2, 3, 4, 50)
    zero = torch.zeros(2, 3, 4)
    y = mastd3.mastd3_target(zero, zero, q1, q2, 1.0, beta=1e4)
    torch.testing.assert_close(y, torch.max(q1, q2).max(-1).values, atol=1e-3, rtol=0)


def test_mastd3_small_beta_tends_to_mean_over_candidates():
    torch.manual_seed(0)
    q1, q2 = torch.randn(2, 3, 4, 50), torch.randn(2, 3, 4, 50)
    zero = torch.zeros(2, 3, 4)
    y = mastd3.mastd3_target(zero, zero, q1, q2, 1.0, beta=1e-6)
    torch.testing.assert_close(y, torch.max(q1, q2).mean(-1), atol=1e-4, rtol=0)


def test_mastd3_scores_candidates_with_max_of_twins():
    q1 = torch.tensor([[[[1.0, 5.0]]]])
    q2 = torch.tensor([[[[4.0, 2.0]]]])
    # beta = 0: plain mean of max(q1, q2) = (4 + 5) / 2
    y = mastd3.mastd3_target(torch.zeros(1, 1, 1), torch.zeros(1, 1, 1), q1, q2, 1.0, beta=0.0)
    torch.testing.assert_close(y, torch.tensor([[[4.5]]]))


def test_mastd3_softmax_is_stable_for_huge_q_values_and_per_seed():
    q = torch.tensor([[[[1e6, 1e6 - 1.0]]], [[[-3.0, 5.0]]]])  # two seeds, one agent, one sample, two candidates
    y = mastd3.mastd3_target(torch.zeros(2, 1, 1), torch.zeros(2, 1, 1), q, q, 1.0, beta=1.0)
    assert torch.isfinite(y).all()
    weight_of_best = 1.0 / (1.0 + torch.exp(torch.tensor(-1.0)))
    torch.testing.assert_close(y[0], (weight_of_best * 1e6 + (1 - weight_of_best) * (1e6 - 1.0)).reshape(1, 1))
    weight_of_five = 1.0 / (1.0 + torch.exp(torch.tensor(-8.0)))  # seed 1's softmax, its own maximum subtracted
    torch.testing.assert_close(y[1], (weight_of_five * 5.0 + (1 - weight_of_five) * -3.0).reshape(1, 1))


SMOOTHING_SCRIPTS = [matd3, m2atd3, mathd3]  # TD3's target smoothing (MADDPG has none, MASTD3 samples candidates)


@pytest.mark.parametrize("script", SMOOTHING_SCRIPTS, ids=lambda s: s.__name__.split(".")[-1])
def test_smoothed_target_actions_scale_and_clip_the_given_noise_and_bound_the_actions(script):
    actions = torch.tensor([[[0.95, 0.0, -0.5, 0.9, -0.9]]])
    noise = torch.tensor([[[1.0, -5.0, 10.0, -0.3, -0.25]]])  # N(0, 1) draws; sigma 0.2 -> 0.2, -1, 2, -0.06, -0.05
    smoothed = script.smoothed_target_actions(actions, noise, policy_noise=0.2, noise_clip=0.5)
    # noise clipped to +-0.5 (the second, third), the sum to [-1, 1] (the first)
    torch.testing.assert_close(smoothed, torch.tensor([[[1.0, -0.5, 0.0, 0.84, -0.95]]]))
    two = script.smoothed_target_actions(torch.cat([actions, -actions]), torch.cat([noise, noise]), 0.2, 0.5)
    torch.testing.assert_close(two[1], torch.tensor([[-0.75, -0.5, 1.0, -0.96, 0.85]]))


def critics_of_seeds(seeds, n_agents, observation_sizes, joint_action_size, hidden_dim):
    return matd3.Critics(n_agents, observation_sizes, joint_action_size, hidden_dim,
                         generators=[torch.Generator().manual_seed(seed) for seed in seeds])


def test_all_agents_critics_agree_with_separate_linear_layers():
    torch.manual_seed(0)
    critics = critics_of_seeds([0, 1], 3, observation_sizes=[1, 3], joint_action_size=2, hidden_dim=8)
    obs, actions = torch.randn(2, 5, 4), torch.randn(2, 3, 5, 2)
    out = critics(obs, actions)
    assert out.shape == (2, 3, 5)
    for k in range(2):
        for i in range(3):
            x = torch.cat([obs[k], actions[k, i]], -1)
            for layer, last in ((critics.fc1, False), (critics.fc2, False), (critics.fc3, True)):
                x = x @ layer.weight[k, i] + layer.bias[k, i]
                x = x if last else torch.relu(x)
            torch.testing.assert_close(out[k, i], x.squeeze(-1))


def test_per_agent_gradient_clipping_matches_clipping_each_agent_alone():
    torch.manual_seed(0)
    critics = critics_of_seeds([0, 1], 2, observation_sizes=[1, 2], joint_action_size=1, hidden_dim=4)
    out = critics(torch.randn(2, 7, 3), torch.randn(2, 2, 7, 1))
    # seed 0's agent 0 and seed 1's agent 1 get large gradients, the other two small ones
    (out[0, 0].sum() * 100.0 + out[0, 1].sum() * 1e-3 + out[1, 0].sum() * 1e-3 + out[1, 1].sum() * 100.0).backward()
    norms = lambda: torch.stack([p.grad.flatten(2).pow(2).sum(-1) for p in critics.parameters()]).sum(0).sqrt()
    norms_before = norms()
    matd3.clip_grad_norm_per_agent(critics, 0.5)
    norms_after = norms()
    large = torch.tensor([[True, False], [False, True]])
    assert (norms_before[large] > 0.5).all() and (norms_before[~large] < 0.5).all()
    torch.testing.assert_close(norms_after[large], torch.full((2,), 0.5), rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(norms_after[~large], norms_before[~large])


# MATHD3 (paper Eq. 13), H_: one seed, 2 agents, batch of 3
H_R = torch.tensor([[[1.0, -1.0, 0.5], [0.0, 2.0, -0.5]]])
H_DONE = torch.tensor([[[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]])
H_Q1 = torch.tensor([[[2.0, 3.0, -1.0], [4.0, -2.0, 0.0]]])
H_Q2 = torch.tensor([[[1.0, 5.0, -3.0], [6.0, -1.0, 1.0]]])
H_Q3 = torch.tensor([[[10.0, 7.0, 2.0], [-4.0, 8.0, 3.0]]])


def test_mathd3_alpha_one_equals_matd3():
    torch.testing.assert_close(mathd3.mathd3_target(H_R, H_DONE, H_Q1, H_Q2, H_Q3, 0.9, alpha=1.0),
                               matd3.matd3_target(H_R, H_DONE, H_Q1, H_Q2, 0.9))


def test_mathd3_alpha_zero_bootstraps_from_the_third_critic_alone():
    torch.testing.assert_close(mathd3.mathd3_target(H_R, H_DONE, H_Q1, H_Q2, H_Q3, 0.9, alpha=0.0), H_R + 0.9 * (1 - H_DONE) * H_Q3)


def test_mathd3_weighs_min_of_twins_against_third_critic_by_hand():
    y = mathd3.mathd3_target(H_R, H_DONE, H_Q1, H_Q2, H_Q3, 0.5, alpha=0.25)
    # agent 0, sample 0: 1 + 0.5 * (0.25 * min(2, 1) + 0.75 * 10); sample 1 ended: -1
    assert y[0, 0, 0].item() == pytest.approx(1 + 0.5 * (0.25 * 1 + 0.75 * 10))
    assert y[0, 0, 1].item() == pytest.approx(-1.0)
    assert y[0, 1, 1].item() == pytest.approx(2 + 0.5 * (0.25 * -2 + 0.75 * 8))
    # a second seed with the critics' roles rotated: its own numbers, seed 0's unchanged
    two = mathd3.mathd3_target(torch.cat([H_R, H_R]), torch.cat([H_DONE, H_DONE]), torch.cat([H_Q1, H_Q3]),
                               torch.cat([H_Q2, H_Q1]), torch.cat([H_Q3, H_Q2]), 0.5, alpha=0.25)
    torch.testing.assert_close(two[0], y[0])
    assert two[1, 0, 0].item() == pytest.approx(1 + 0.5 * (0.25 * min(10, 2) + 0.75 * 1))


def test_third_critic_changes_the_target_only_when_alpha_is_below_one():
    torch.manual_seed(1)
    next_q = [torch.randn(2, 2, 5) for _ in range(3)]
    r, done = torch.randn(2, 2, 5), torch.zeros(2, 2, 5)
    assert not torch.allclose(mathd3.mathd3_target(r, done, *next_q, 0.95, 0.5), matd3.matd3_target(r, done, *next_q[:2], 0.95))
