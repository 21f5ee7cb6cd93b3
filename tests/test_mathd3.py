"""MATHD3 (mathd3.py, paper Eq. 13): its target and its third critic."""

import copy

import pytest
import torch

from cleanrl_marl import mathd3, matd3

R = torch.tensor([[1.0, -1.0, 0.5], [0.0, 2.0, -0.5]])
DONE = torch.tensor([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
Q1 = torch.tensor([[2.0, 3.0, -1.0], [4.0, -2.0, 0.0]])
Q2 = torch.tensor([[1.0, 5.0, -3.0], [6.0, -1.0, 1.0]])
Q3 = torch.tensor([[10.0, 7.0, 2.0], [-4.0, 8.0, 3.0]])


def test_mathd3_alpha_one_equals_matd3():
    torch.testing.assert_close(mathd3.mathd3_target(R, DONE, Q1, Q2, Q3, 0.9, alpha=1.0),
                               matd3.matd3_target(R, DONE, Q1, Q2, 0.9))


def test_mathd3_alpha_zero_bootstraps_from_the_third_critic_alone():
    torch.testing.assert_close(mathd3.mathd3_target(R, DONE, Q1, Q2, Q3, 0.9, alpha=0.0), R + 0.9 * (1 - DONE) * Q3)


def test_mathd3_weighs_min_of_twins_against_third_critic_by_hand():
    y = mathd3.mathd3_target(R, DONE, Q1, Q2, Q3, 0.5, alpha=0.25)
    # agent 0, sample 0: 1 + 0.5 * (0.25 * min(2, 1) + 0.75 * 10); sample 1 ended: -1
    assert y[0, 0].item() == pytest.approx(1 + 0.5 * (0.25 * 1 + 0.75 * 10))
    assert y[0, 1].item() == pytest.approx(-1.0)
    assert y[1, 1].item() == pytest.approx(2 + 0.5 * (0.25 * -2 + 0.75 * 8))


def test_third_critic_is_trained_and_soft_updated_like_the_twins():
    torch.manual_seed(0)
    obs_sizes, action_sizes = [3, 11], [3, 5]
    args = mathd3.Args(batch_size=16, hidden_dim=8, alpha=0.5)
    actors = [mathd3.Actor(o, a, 8) for o, a in zip(obs_sizes, action_sizes)]
    critics = [mathd3.Critics(2, obs_sizes, 8, 8) for _ in range(3)]
    targets = copy.deepcopy(critics)
    nets = mathd3.Networks(actors, copy.deepcopy(actors), critics[0], critics[1], targets[0], targets[1],
                           critics[2], targets[2],
                           torch.optim.Adam([p for a in actors for p in a.parameters()], lr=1e-2),
                           torch.optim.Adam([p for c in critics for p in c.parameters()], lr=1e-2))
    batch = (torch.randn(16, 14), torch.randn(16, 14), torch.rand(16, 8) * 2 - 1, torch.randn(2, 16), torch.zeros(2, 16))
    flat = lambda m: torch.cat([p.detach().flatten().clone() for p in m.parameters()])  # noqa: E731
    qf3_before, target_before = flat(critics[2]), flat(targets[2])
    metrics = mathd3.update(batch, nets, mathd3.slices_of(obs_sizes), mathd3.slices_of(action_sizes), args, 1)
    assert not torch.equal(qf3_before, flat(critics[2])) and metrics["qf3_loss"].shape == (2,)
    assert torch.equal(target_before, flat(targets[2])), "targets move only on the policy-delay step"
    mathd3.update(batch, nets, mathd3.slices_of(obs_sizes), mathd3.slices_of(action_sizes), args, 2)
    assert not torch.equal(target_before, flat(targets[2]))


def test_third_critic_changes_the_target_only_when_alpha_is_below_one():
    torch.manual_seed(1)
    next_q = [torch.randn(2, 5) for _ in range(3)]
    r, done = torch.randn(2, 5), torch.zeros(2, 5)
    assert not torch.allclose(mathd3.mathd3_target(r, done, *next_q, 0.95, 0.5), matd3.matd3_target(r, done, *next_q[:2], 0.95))
