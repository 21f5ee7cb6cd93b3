"""MASTD3's candidate Q-values: the script's plain formula against a definition by hand, and the fast form
(cleanrl_marl/mastd3_fast.py) against the plain formula, on the same tensors; with one seed and with several
(--num-seeds), where each seed's values are the ones it gets alone."""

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
    """The straightforward candidate sets A'_i: (seeds, n, B, K, joint_action), agent i's part replaced."""
    k = own_candidates[0].shape[1]  # candidate-major: agent i's (seeds, K, B, action_i)
    joint = target_actions[:, None, :, None, :].repeat(1, len(action_slices), 1, k, 1)
    for i, s in enumerate(action_slices):
        joint[:, i, :, :, s] = own_candidates[i].transpose(1, 2)
    return joint


def by_hand_candidate_q(critics, obs, joint):
    """The critics on each state repeated K times, state-major: the definition of the candidates' Q-values."""
    seeds, n, batch, k, action_size = joint.shape
    repeated = obs[:, :, None, :].expand(-1, -1, k, -1).reshape(seeds, batch * k, -1)
    return critics(repeated, joint.reshape(seeds, n, batch * k, action_size)).view(seeds, n, batch, k)


def setup(batch=9, k=6, seeds=(0,)):
    """Critics of `seeds` (their generators draw the weights, then the candidates' noise, as in a run), states and
    target actions drawn from torch's global generator: the same inputs for every seed set of one size."""
    generators = mastd3.seed_generators(seeds)
    critics = mastd3.Critics(2, OBS_SIZES, sum(ACTION_SIZES), hidden_dim=8, generators=generators)
    torch.manual_seed(100 + batch)
    obs = torch.randn(len(seeds), batch, sum(OBS_SIZES))
    target_actions = torch.rand(len(seeds), batch, sum(ACTION_SIZES)) * 2 - 1
    slices = mastd3.slices_of(ACTION_SIZES)
    own = mastd3.candidate_actions(target_actions, slices, k, noise=0.2, noise_clip=0.5, generators=generators)
    return critics, obs, target_actions, slices, own


SEED_SETS = pytest.mark.parametrize("seeds", [(0,), (7, 8, 9)], ids=["one seed", "three seeds"])


@SEED_SETS
def test_plain_candidate_q_values_are_the_critics_on_each_state_with_each_joint_candidate(seeds):
    critics, obs, target_actions, slices, own = setup(seeds=seeds)
    with torch.no_grad():
        by_hand = by_hand_candidate_q(critics, obs, joint_candidates(target_actions, own, slices))
        plain = mastd3.candidate_q_values(critics, obs, target_actions, own, slices)
        one = critics(obs, joint_candidates(target_actions, own, slices)[:, :, :, 2])  # candidate 2 alone
    assert plain.shape == (len(seeds), 2, 9, 6)
    close(plain, by_hand)
    close(plain[..., 2], one)


@SEED_SETS
def test_fast_candidate_q_values_equal_the_plain_formula(seeds):
    critics, obs, target_actions, slices, own = setup(seeds=seeds)
    with torch.no_grad():
        plain = mastd3.candidate_q_values(critics, obs, target_actions, own, slices)
        # one candidate per chunk, 4 per chunk (a ragged last chunk of 2), everything in one chunk
        for chunk_rows in (1, 36, 2048):
            fast = mastd3_fast.candidate_q_values(critics, obs, target_actions, own, slices, chunk_rows=chunk_rows)
            close(fast, plain)  # the same sums, grouped differently


@pytest.mark.parametrize("candidate_q_values", [mastd3.candidate_q_values, mastd3_fast.candidate_q_values])
def test_candidate_q_values_use_each_agents_own_candidates_and_the_others_target_actions(candidate_q_values):
    critics, obs, target_actions, slices, own = setup(seeds=(7, 8, 9))
    changed = [own[0].clone(), own[1].clone()]
    changed[1][1] += 0.3  # move only agent 1's candidates of the second seed
    with torch.no_grad():
        before = candidate_q_values(critics, obs, target_actions, own, slices)
        after = candidate_q_values(critics, obs, target_actions, changed, slices)
    assert torch.equal(before[:, 0], after[:, 0]), "agent 0's candidates hold agent 1 at its target action"
    assert torch.equal(before[[0, 2]], after[[0, 2]]), "the other seeds' values read only their own candidates"
    assert not torch.allclose(before[1, 1], after[1, 1])


@pytest.mark.parametrize("candidate_q_values", [mastd3.candidate_q_values, mastd3_fast.candidate_q_values])
def test_a_seed_among_others_gets_the_candidates_and_values_it_gets_alone(candidate_q_values):
    critics, obs, target_actions, slices, own = setup(seeds=(7, 8, 9))
    alone_generators = mastd3.seed_generators([8])  # seed 8 alone: its critic's weights, then its candidates
    alone_critics = mastd3.Critics(2, OBS_SIZES, sum(ACTION_SIZES), hidden_dim=8, generators=alone_generators)
    alone_own = mastd3.candidate_actions(target_actions[1:2], slices, 6, noise=0.2, noise_clip=0.5,
                                         generators=alone_generators)
    assert torch.equal(alone_critics.fc1.weight[0], critics.fc1.weight[1])
    for i in range(len(slices)):
        assert torch.equal(alone_own[i][0], own[i][1]), "seed 8's candidate noise, drawn as alone"
    with torch.no_grad():
        together = candidate_q_values(critics, obs, target_actions, own, slices)
        alone = candidate_q_values(alone_critics, obs[1:2], target_actions[1:2], alone_own, slices)
    close(together[1:2], alone)  # the same sums (float64), batched with other seeds or not


def test_candidate_actions_draw_one_gaussian_block_per_agent_in_agent_order_from_each_seeds_generator():
    target_actions = torch.rand(2, 4, sum(ACTION_SIZES)) * 2 - 1
    slices = mastd3.slices_of(ACTION_SIZES)
    own = mastd3.candidate_actions(target_actions, slices, 5, noise=0.2, noise_clip=0.5,
                                   generators=mastd3.seed_generators([3, 4]))
    for seed, generator in enumerate(mastd3.seed_generators([3, 4])):
        for i, s in enumerate(slices):
            noise = (torch.randn(4, 5, ACTION_SIZES[i], generator=generator) * 0.2).clamp(-0.5, 0.5)
            expected = (target_actions[seed, :, None, s] + noise).clamp(-1.0, 1.0)
            assert own[i].shape == (2, 5, 4, ACTION_SIZES[i])  # candidate-major
            assert torch.equal(own[i][seed], expected.transpose(0, 1))


@SEED_SETS
def test_fast_target_equals_plain_target_with_the_same_noise(seeds):
    critics_1, obs, target_actions, slices, own = setup(batch=16, k=50, seeds=seeds)
    critics_2 = mastd3.Critics(2, OBS_SIZES, sum(ACTION_SIZES), hidden_dim=8,
                               generators=mastd3.seed_generators([100 + seed for seed in seeds]))
    shape = (len(seeds), 2, 16)
    rewards, terminations = torch.randn(shape), (torch.rand(shape) < 0.2).to(torch.get_default_dtype())
    with torch.no_grad():
        plain, fast = [mastd3.mastd3_target(rewards, terminations, q(critics_1, obs, target_actions, own, slices),
                                            q(critics_2, obs, target_actions, own, slices), 0.95, beta=2.0)
                       for q in (mastd3.candidate_q_values, mastd3_fast.candidate_q_values)]
    close(fast, plain)


def test_update_with_the_plain_target_moves_the_critics_as_the_fast_one():
    """`--no-fast-target` runs the plain formula: the same update, to rounding, on every seed of the networks."""
    from tests.test_updates import flat, make_nets

    def batch_of(seeds, batch_size=16, n=len(OBS_SIZES)):  # (seeds, B, ...), rewards (seeds, n_agents, B)
        g = torch.Generator().manual_seed(1)
        obs, next_obs = (torch.randn(seeds, batch_size, sum(OBS_SIZES), generator=g) for _ in range(2))
        actions = torch.rand(seeds, batch_size, sum(ACTION_SIZES), generator=g) * 2 - 1
        return obs, next_obs, actions, torch.randn(seeds, n, batch_size, generator=g), torch.zeros(seeds, n, batch_size)

    moved = []
    for fast in (True, False):
        args, nets = make_nets(mastd3)
        args.fast_target = fast
        seeds = len(nets.qf1.fc1.weight)
        before = flat([nets.qf1, nets.qf2])
        mastd3.update(batch_of(seeds), nets, mastd3.slices_of(OBS_SIZES), mastd3.slices_of(ACTION_SIZES), args, 1,
                      mastd3.seed_generators(range(5, 5 + seeds)))  # the same candidate noise
        moved.append(flat([nets.qf1, nets.qf2]) - before)
    assert moved[0].abs().max() > 0
    torch.testing.assert_close(moved[0], moved[1], rtol=0, atol=1e-8)  # through Adam's division (conftest's float64)


def test_fast_candidate_q_values_at_the_benchmark_sizes():
    """simple_spread's sizes (3 agents, observations 18, actions 5), hidden 64, K = 50, several chunks."""
    generators = mastd3.seed_generators([1])
    critics = mastd3.Critics(3, [18] * 3, 15, hidden_dim=64, generators=generators)
    obs, target_actions = torch.randn(1, 100, 54), torch.rand(1, 100, 15) * 2 - 1
    slices = mastd3.slices_of([5] * 3)
    own = mastd3.candidate_actions(target_actions, slices, 50, noise=0.2, noise_clip=0.5, generators=generators)
    with torch.no_grad():
        plain = mastd3.candidate_q_values(critics, obs, target_actions, own, slices)
        fast = mastd3_fast.candidate_q_values(critics, obs, target_actions, own, slices, chunk_rows=700)  # 7 a chunk
    close(fast, plain)


def test_fast_candidate_q_values_equal_the_plain_formula_on_tank_critics():
    """Tank: each state's observations go through the encoder once, in both forms."""
    from cleanrl_marl.envs import make_env

    envs = make_env("tank_scoring", num_envs=6, groups=2)  # two seeds' 3 copies each
    obs = torch.as_tensor(np.concatenate(envs.reset(seed=[0, 1]), 1)).to(torch.get_default_dtype()).view(2, 3, -1)
    envs.close()
    generators = mastd3.seed_generators([2, 3])
    critics = mastd3.Critics(envs.num_agents, envs.observation_sizes, sum(envs.action_sizes), hidden_dim=16,
                             layout=envs.observation_layouts[0], encoder_width=8, generators=generators)
    target_actions = torch.rand(2, 3, sum(envs.action_sizes)) * 2 - 1
    slices = mastd3.slices_of(envs.action_sizes)
    own = mastd3.candidate_actions(target_actions, slices, 5, noise=0.2, noise_clip=0.5, generators=generators)
    with torch.no_grad():
        plain = mastd3.candidate_q_values(critics, obs, target_actions, own, slices)
        fast = mastd3_fast.candidate_q_values(critics, obs, target_actions, own, slices)
        by_hand = by_hand_candidate_q(critics, obs, joint_candidates(target_actions, own, slices))
    close(plain, by_hand)
    close(fast, plain)
