"""MASTD3's candidate Q-values, fast: the same values as mastd3.py's `candidate_q_values`, several times faster.

mastd3.py computes agent i's Q'(s', a) for its K candidate actions a as the paper writes it:
the critic on each state repeated K times with the joint target action whose agent-i part is each
candidate. This module computes the same values (to float32 rounding;
tests/test_mastd3_speed.py) in the form that is fast on a CPU, as LeanRL keeps its fast scripts
beside CleanRL's plain ones; mastd3.py uses it unless run with `--no-fast-target`. How and by how
much: docs/mastd3.md, "Speed-up of the candidate target".

It reads the critics' weights directly, so it assumes mastd3.py's `Critics`: `encode`, and three
per-seed, per-agent linear layers `fc1`, `fc2`, `fc3` with `weight` (seeds, n_agents, in, out) and
`bias` (seeds, n_agents, 1, out), ReLU between them.
"""

from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F


def candidate_q_values(critics: torch.nn.Module, next_obs: torch.Tensor, target_actions: torch.Tensor,
                       own_candidates: Sequence[torch.Tensor], action_slices: Sequence[slice],
                       chunk_rows: int = 2048) -> torch.Tensor:
    """Q-values of every agent's K candidates: (seeds, B, joint_obs), (seeds, B, joint_action),
    [(seeds, K, B, act_i)] -> (seeds, n, B, K).

    State b's candidate k for agent i is the joint target action with agent i's part replaced by
    own_candidates[i][:, k, b]; agent i's critic of each seed scores it. Three changes make it fast:
    - the first layer's part that is the same for all of a state's candidates (observations,
      the other agents' target actions, bias) is computed once per state: per candidate only
      agent i's own action goes through the first layer;
    - the candidates go through a chunk of whole candidates at a time (about `chunk_rows` rows),
      so each layer's activations stay in the CPU cache, in buffers reused from chunk to chunk;
      candidate-major rows make a chunk one slice and the per-state part one broadcast add;
    - the second layer's bias b moves past its ReLU, relu(z + b) = max(z, -b) + b, and the + b
      through the linear third layer into its bias: no pass over the rows to add b.
    Each seed's networks go through these steps on their own, as when the seed runs alone: one `bmm`
    over the seeds is slower, a chunk of whole candidates of every seed holding seeds times the rows.
    """
    joint_features = critics.encode(next_obs)  # each state's observations encoded once, not K times
    n_agents, (seeds, k, batch_size, _) = len(action_slices), own_candidates[0].shape
    action_size, hidden = target_actions.shape[-1], critics.fc2.weight.shape[-1]
    w_obs, w_actions = critics.fc1.weight.split([joint_features.shape[-1], action_size], dim=2)
    rows = max(1, chunk_rows // batch_size) * batch_size  # whole candidates per chunk
    h1, h2 = target_actions.new_empty(rows, hidden), target_actions.new_empty(rows, hidden)
    q_values = target_actions.new_empty(seeds, n_agents, k * batch_size, 1)
    for seed in range(seeds):
        for i, s in enumerate(action_slices):
            others = target_actions[seed].clone()
            others[:, s] = 0.0  # agent i's own part comes from its candidates
            per_state = torch.addmm(critics.fc1.bias[seed, i], joint_features[seed], w_obs[seed, i])
            per_state.addmm_(others, w_actions[seed, i])
            fc2_weight, fc2_bias = critics.fc2.weight[seed, i], critics.fc2.bias[seed, i, 0]
            fc3_weight, minus_fc2_bias = critics.fc3.weight[seed, i], -fc2_bias
            own_rows = own_candidates[i][seed].reshape(k * batch_size, -1)
            # plain matmuls per seed and agent: about 2x faster than `baddbmm` here
            for own, q in zip(own_rows.split(rows), q_values[seed, i].split(rows)):
                x = torch.mm(own, w_actions[seed, i, s], out=h1[: len(own)])
                F.relu_(x.view(-1, batch_size, hidden).add_(per_state))
                x = torch.mm(x, fc2_weight, out=h2[: len(own)]).clamp_(min=minus_fc2_bias)  # relu(z + b) - b
                torch.mm(x, fc3_weight, out=q)
            q_values[seed, i].add_(fc2_bias @ fc3_weight + critics.fc3.bias[seed, i])  # the + b through the third layer
    return q_values.view(seeds, n_agents, k, batch_size).transpose(2, 3)
