"""The evaluation helpers that need no trained checkpoint."""

import numpy as np
import pytest

from cleanrl_marl.evaluation import with_noise


def constant_policy(observations):
    return [np.full((len(obs), 3), 0.9, dtype=np.float32) for obs in observations]


def test_noisy_policy_adds_gaussian_noise_and_clips_to_the_action_range():
    observations = [np.zeros((20_000, 5), np.float32)]
    (plain,) = with_noise(constant_policy, 0.0, np.random.default_rng(0))(observations)
    np.testing.assert_array_equal(plain, np.float32(0.9))
    (noisy,) = with_noise(constant_policy, 0.3, np.random.default_rng(0))(observations)
    assert noisy.dtype == np.float32 and noisy.min() >= -1.0 and noisy.max() == 1.0
    below = noisy[noisy < 1.0]  # the unclipped part is 0.9 + N(0, 0.3) below 1.0
    assert abs(np.mean(noisy == 1.0) - 0.369) < 0.02  # P(N(0, 0.3) > 0.1) = 0.369
    # its median is N(0, 0.3)'s quantile 0.631 / 2 = 0.316 (z = -0.479): 0.9 - 0.3 * 0.479
    assert abs(np.median(below) - 0.756) < 0.01
    with pytest.raises(ValueError, match="noise standard deviation"):
        with_noise(constant_policy, -0.1, np.random.default_rng(0))
