# docs and experiment results can be found at docs/mastd3.md
"""MASTD3: MATD3 whose target is a softmax over agent i's own candidate actions, scored by the max of its twin critics (paper Eq. 19-20)."""
import os
import random
import time
from collections import deque
from dataclasses import dataclass
from typing import Optional

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
import tyro
from torch.utils.tensorboard import SummaryWriter

from cleanrl_marl.envs import env_defaults, make_env


@dataclass
class Args:
    exp_name: str = os.path.basename(__file__)[: -len(".py")]
    """the name of this experiment"""
    seed: int = 1
    """seed of the experiment"""
    torch_deterministic: bool = True
    """if toggled, `torch.backends.cudnn.deterministic=True`"""
    torch_threads: int = 1
    """number of CPU threads torch may use (1 is fastest for these small networks on 2 cores)"""
    cuda: bool = False
    """if toggled, cuda will be enabled (if available)"""
    save_model: bool = False
    """whether to save the model (actors, critics, args) into the `runs/{run_name}` folder"""
    log_interval: int = 25_000
    """env steps between the one-line progress summaries on the terminal"""

    # Algorithm specific arguments
    env: str = "simple_spread"
    """the id of the environment (simple_spread, simple_speaker_listener, tank_scoring, tank_battle, or a PettingZoo module path)"""
    mpe_backend: str = "batched"
    """for MPE ids: `batched` (numpy, all env copies at once, tested equal to mpe2) or `mpe2` (mpe2's own env)"""
    reward_mode: Optional[str] = None
    """`sum` (team reward), `shared` or `individual`; default per env (docs/envs.md)"""
    max_cycles: Optional[int] = None
    """episode length; default: the env's own (25 for the MPE tasks, the scenario's for tank)"""
    total_timesteps: int = 1_500_000
    """total env steps of the experiment, summed over the env copies (60,000 episodes of 25 steps)"""
    num_envs: int = 8
    """the number of env copies stepped together"""
    actor_learning_rate: float = 0.01
    """the learning rate of the actors' optimizer"""
    critic_learning_rate: float = 0.01
    """the learning rate of the critics' optimizer"""
    buffer_size: int = 1_000_000
    """the replay memory buffer size (transitions)"""
    gamma: float = 0.95
    """the discount factor gamma"""
    tau: float = 0.01
    """target smoothing coefficient"""
    batch_size: int = 1024
    """the batch size of samples from the replay memory"""
    hidden_dim: int = 64
    """the width of the two hidden layers of every actor and critic"""
    max_grad_norm: float = 0.5
    """the gradient norm clip of each agent's actor and critics"""
    exploration_noise: float = 0.1
    """the standard deviation of the Gaussian exploration noise (in units of half the action range)"""
    learning_starts: int = 25_600
    """env steps of uniformly random actions before learning starts"""
    train_frequency: int = 100
    """env steps between two updates (each update trains every agent once)"""
    policy_frequency: int = 2
    """the policy delay d: actors and targets are updated every d-th critic update"""
    policy_noise: float = 0.2
    """the standard deviation of the noise that samples each agent's candidate target actions (half action ranges)"""
    noise_clip: float = 0.5
    """the clip of the candidate sampling noise (in units of half the action range)"""
    num_candidates: int = 50
    """K: the number of candidate actions of agent i in its softmax target"""
    beta: float = 1.0
    """the inverse temperature of the softmax over the candidates' Q-values (large: max, 0: mean)"""
    eval_interval: int = 100_000
    """env steps between evaluations of the deterministic policy (0 turns evaluation off)"""
    eval_episodes: int = 10
    """the number of episodes of each evaluation"""


class Actor(nn.Module):
    """One agent's deterministic policy: its own observation -> action in [-1, 1]."""

    def __init__(self, obs_size: int, action_size: int, hidden_dim: int):
        super().__init__()
        self.fc1 = nn.Linear(obs_size, hidden_dim)
        self.fc2 = nn.Linear(hidden_dim, hidden_dim)
        self.fc_mu = nn.Linear(hidden_dim, action_size)

    def forward(self, x):
        x = F.relu(self.fc1(x))
        x = F.relu(self.fc2(x))
        return torch.tanh(self.fc_mu(x))


class AgentsLinear(nn.Module):
    """`n_agents` independent linear layers applied together: (n_agents, B, in) -> (n_agents, B, out)."""

    def __init__(self, n_agents: int, in_features: int, out_features: int):
        super().__init__()
        bound = 1.0 / np.sqrt(in_features)  # nn.Linear's default initialisation, per agent
        self.weight = nn.Parameter(torch.empty(n_agents, in_features, out_features).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(n_agents, 1, out_features).uniform_(-bound, bound))

    def forward(self, x):
        return torch.baddbmm(self.bias, x, self.weight)


class Critics(nn.Module):
    """Every agent's centralised Q-network, one per agent, evaluated in one batched pass.

    Input: all agents' observations and actions, (n_agents, B, joint_obs + joint_action), where
    row i is what agent i's critic is asked about. Output: (n_agents, B) Q-values.
    """

    def __init__(self, n_agents: int, joint_obs_size: int, joint_action_size: int, hidden_dim: int):
        super().__init__()
        self.joint_obs_size = joint_obs_size
        self.fc1 = AgentsLinear(n_agents, joint_obs_size + joint_action_size, hidden_dim)
        self.fc2 = AgentsLinear(n_agents, hidden_dim, hidden_dim)
        self.fc3 = AgentsLinear(n_agents, hidden_dim, 1)

    def forward(self, joint_obs, joint_actions):
        x = torch.cat([joint_obs, joint_actions], -1)
        x = F.relu(self.fc1(x))
        x = F.relu(self.fc2(x))
        return self.fc3(x).squeeze(-1)

    def candidates_forward(self, joint_obs, candidates):
        """Q-values of K candidate joint actions per state: (n, B, obs), (n, B, K, act) -> (n, B, K).

        Same result as `forward` on each state repeated K times, but faster: the first layer's
        observation part is computed once per state (it does not depend on the candidate), and
        each agent gets one large matmul per layer (about 2x faster than `baddbmm` at B * K rows).
        """
        n_agents, batch_size, k, action_size = candidates.shape
        w_obs, w_actions = self.fc1.weight.split([self.joint_obs_size, action_size], dim=1)
        q_values = []
        for i in range(n_agents):
            from_obs = torch.addmm(self.fc1.bias[i], joint_obs[i], w_obs[i])
            x = candidates[i].reshape(batch_size * k, action_size) @ w_actions[i]
            x = F.relu_(x.view(batch_size, k, -1) + from_obs[:, None, :]).view(batch_size * k, -1)
            x = F.relu_(torch.addmm(self.fc2.bias[i], x, self.fc2.weight[i]))
            q_values.append(torch.addmm(self.fc3.bias[i], x, self.fc3.weight[i]).view(batch_size, k))
        return torch.stack(q_values)


class ReplayBuffer:
    """Transitions of all agents, stored as joint (concatenated) observation and action rows."""

    def __init__(self, capacity: int, joint_obs_size: int, joint_action_size: int, n_agents: int, device):
        self.capacity, self.device, self.size, self.pos = capacity, device, 0, 0
        needed = capacity * 4 * (2 * joint_obs_size + joint_action_size + 2 * n_agents)
        available = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        if needed > 0.8 * available:  # fail now with advice, not later with the OOM killer
            raise MemoryError(f"a replay buffer of {capacity:,} transitions needs {needed / 2**30:.1f} GiB "
                              f"of {available / 2**30:.1f} GiB RAM: lower --buffer-size")
        self.obs = np.zeros((capacity, joint_obs_size), dtype=np.float32)
        self.next_obs = np.zeros((capacity, joint_obs_size), dtype=np.float32)
        self.actions = np.zeros((capacity, joint_action_size), dtype=np.float32)
        self.rewards = np.zeros((capacity, n_agents), dtype=np.float32)
        self.terminations = np.zeros((capacity, n_agents), dtype=np.float32)

    def add(self, obs, next_obs, actions, rewards, terminations):
        rows = (self.pos + np.arange(len(obs))) % self.capacity
        self.obs[rows], self.next_obs[rows], self.actions[rows] = obs, next_obs, actions
        self.rewards[rows], self.terminations[rows] = rewards, terminations
        self.pos = (self.pos + len(obs)) % self.capacity
        self.size = min(self.size + len(obs), self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator):
        rows = rng.integers(0, self.size, size=batch_size)
        as_tensor = lambda array: torch.as_tensor(array[rows], device=self.device)
        # rewards and terminations agent-first, (n_agents, B), like the critics' outputs
        return (as_tensor(self.obs), as_tensor(self.next_obs), as_tensor(self.actions),
                as_tensor(self.rewards).T, as_tensor(self.terminations).T)


def joint_actions_of(actors, obs, obs_slices):
    """Every agent's actor on its own slice of the joint observation, concatenated: (B, joint_action)."""
    return torch.cat([actor(obs[:, s]) for actor, s in zip(actors, obs_slices)], dim=1)


def candidate_actions(target_actions, action_slices, num_candidates: int, noise: float, noise_clip: float):
    """Each agent's candidate set A'_i: (n_agents, B, K, joint_action).

    Row i holds K copies of the joint target action pi'(o') in which only agent i's action is
    resampled, clip(pi'_i(o'_i) + clip(N(0, sigma^2), -c, c), -1, 1); every other agent keeps its
    target action (SD3's sampling, restricted to one agent as in the paper's Eq. 20).
    """
    n_agents = len(action_slices)
    candidates = target_actions[None, :, None, :].repeat(n_agents, 1, num_candidates, 1)
    for i, s in enumerate(action_slices):
        own = candidates[i, :, :, s]
        sampled = own + (torch.randn_like(own) * noise).clamp(-noise_clip, noise_clip)
        candidates[i, :, :, s] = sampled.clamp(-1.0, 1.0)
    return candidates


def softmax_value(q_values, beta: float):
    """sum_k softmax(beta * Q)_k * Q_k over the last axis; the max is subtracted first for stability."""
    weights = torch.softmax(beta * (q_values - q_values.max(-1, keepdim=True).values), dim=-1)
    return (weights * q_values).sum(-1)


def mastd3_target(rewards, terminations, candidate_q1, candidate_q2, gamma: float, beta: float):
    """y_i = r_i + gamma * softmax_beta(max_j Q'_{i,j}(s', a) for a in A'_i).

    candidate_q1/2: (n_agents, B, K), agent i's twin target critics on its K candidates;
    rewards, terminations: (n_agents, B). The max (not min) of the twins offsets the softmax's
    underestimation (the paper's choice).
    """
    q_hat = torch.max(candidate_q1, candidate_q2)
    return rewards + gamma * (1.0 - terminations) * softmax_value(q_hat, beta)


def clip_grad_norm_per_agent(module: nn.Module, max_norm: float):
    """Clip each agent's part of an `AgentsLinear` stack to `max_norm`, as separate networks would be."""
    grads = [p.grad for p in module.parameters()]
    norms = torch.stack([g.flatten(1).pow(2).sum(1) for g in grads]).sum(0).sqrt()
    scale = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(scale.view(-1, *([1] * (g.dim() - 1))))


def soft_update(net: nn.Module, target: nn.Module, tau: float):
    for param, target_param in zip(net.parameters(), target.parameters()):
        target_param.data.mul_(1.0 - tau).add_(param.data, alpha=tau)


def update(batch, nets, optimizers, obs_slices, action_slices, args: Args, update_index: int):
    """One MASTD3 update of every agent: twin critics always, actors and targets every d-th call."""
    actors, target_actors, qf1, qf2, qf1_target, qf2_target = nets
    actor_optimizer, q_optimizer = optimizers
    obs, next_obs, actions, rewards, terminations = batch
    n_agents = len(actors)
    with torch.no_grad():
        candidates = candidate_actions(joint_actions_of(target_actors, next_obs, obs_slices), action_slices,
                                       args.num_candidates, args.policy_noise, args.noise_clip)
        next_obs_all = next_obs.expand(n_agents, -1, -1)
        candidate_q1 = qf1_target.candidates_forward(next_obs_all, candidates)
        candidate_q2 = qf2_target.candidates_forward(next_obs_all, candidates)
        target = mastd3_target(rewards, terminations, candidate_q1, candidate_q2, args.gamma, args.beta)

    obs_all, actions_all = obs.expand(n_agents, -1, -1), actions.expand(n_agents, -1, -1)
    qf1_values, qf2_values = qf1(obs_all, actions_all), qf2(obs_all, actions_all)
    qf1_loss = F.mse_loss(qf1_values, target, reduction="none").mean(1)  # per agent
    qf2_loss = F.mse_loss(qf2_values, target, reduction="none").mean(1)
    q_optimizer.zero_grad()
    (qf1_loss + qf2_loss).sum().backward()
    clip_grad_norm_per_agent(qf1, args.max_grad_norm)
    clip_grad_norm_per_agent(qf2, args.max_grad_norm)
    q_optimizer.step()
    metrics = {"qf1_loss": qf1_loss.detach(), "qf2_loss": qf2_loss.detach(),
               "qf1_values": qf1_values.detach().mean(1), "qf2_values": qf2_values.detach().mean(1)}

    if update_index % args.policy_frequency == 0:
        # agent i's critic 1 judges agent i's new action, the other agents' actions come from the batch
        policy_actions = [actor(obs[:, s]) for actor, s in zip(actors, obs_slices)]
        per_agent_inputs = torch.stack([
            torch.cat([policy_actions[k] if k == i else actions[:, s] for k, s in enumerate(action_slices)], 1)
            for i in range(n_agents)
        ])
        actor_loss = -qf1(obs_all, per_agent_inputs).mean(1)
        actor_optimizer.zero_grad()
        actor_loss.sum().backward()
        for actor in actors:
            nn.utils.clip_grad_norm_(actor.parameters(), args.max_grad_norm)
        actor_optimizer.step()
        for actor, target_actor in zip(actors, target_actors):
            soft_update(actor, target_actor, args.tau)
        soft_update(qf1, qf1_target, args.tau)
        soft_update(qf2, qf2_target, args.tau)
        metrics["actor_loss"] = actor_loss.detach()
    return metrics


def to_env_actions(actions, envs):
    """Rescale actions from the actors' [-1, 1] to each agent's env bounds."""
    return [low + (a + 1.0) * 0.5 * (high - low) for a, low, high in zip(actions, envs.action_lows, envs.action_highs)]


def evaluate(actors, eval_envs, num_episodes: int, obs_slices, device):
    """Mean team return of the deterministic policy over `num_episodes` episodes."""
    returns = []
    obs = eval_envs.reset()
    while len(returns) < num_episodes:
        with torch.no_grad():
            joint_obs = torch.as_tensor(np.concatenate(obs, 1), device=device)
            actions = [actor(joint_obs[:, s]).cpu().numpy() for actor, s in zip(actors, obs_slices)]
        obs, _, _, _, infos = eval_envs.step(to_env_actions(actions, eval_envs))
        if "episodes" in infos:
            returns.extend(infos["episodes"].team_return.tolist())
    return float(np.mean(returns[:num_episodes]))


def slices_of(sizes):
    """Consecutive slices for blocks of the given sizes: [3, 11] -> [slice(0, 3), slice(3, 14)]."""
    ends = np.cumsum(sizes)
    return [slice(int(end - size), int(end)) for size, end in zip(sizes, ends)]


def check_args(args: Args):
    for name in ("total_timesteps", "num_envs", "buffer_size", "batch_size", "hidden_dim",
                 "train_frequency", "policy_frequency", "eval_episodes", "num_candidates"):
        if getattr(args, name) <= 0:
            raise ValueError(f"--{name.replace('_', '-')} must be positive, got {getattr(args, name)}")
    for name in ("learning_starts", "eval_interval", "exploration_noise", "policy_noise", "noise_clip", "beta"):
        if getattr(args, name) < 0:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 0, got {getattr(args, name)}")


if __name__ == "__main__":
    args = tyro.cli(Args, default=env_defaults(Args))  # the paper's defaults for --env (envs.ENV_DEFAULTS)
    check_args(args)
    run_name = f"{args.env}__{args.exp_name}__{args.seed}__{int(time.time())}"

    # TRY NOT TO MODIFY: seeding
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.backends.cudnn.deterministic = args.torch_deterministic
    torch.set_num_threads(args.torch_threads)
    rng = np.random.default_rng(args.seed)
    device = torch.device("cuda" if torch.cuda.is_available() and args.cuda else "cpu")

    # env setup
    envs = make_env(args.env, args.num_envs, seed=args.seed, reward_mode=args.reward_mode,
                    mpe_backend=args.mpe_backend, max_cycles=args.max_cycles)
    eval_envs = make_env(args.env, args.eval_episodes, seed=args.seed + 10_000, reward_mode=args.reward_mode,
                         mpe_backend=args.mpe_backend, max_cycles=args.max_cycles)
    n_agents = envs.n_agents
    obs_slices, action_slices = slices_of(envs.observation_sizes), slices_of(envs.action_sizes)
    joint_obs_size, joint_action_size = sum(envs.observation_sizes), sum(envs.action_sizes)
    # the run folder is made only once the env exists, so a bad --env leaves nothing behind
    writer = SummaryWriter(f"runs/{run_name}")
    writer.add_text(
        "hyperparameters",
        "|param|value|\n|-|-|\n%s" % ("\n".join([f"|{key}|{value}|" for key, value in vars(args).items()])),
    )

    actors = [Actor(o, a, args.hidden_dim).to(device) for o, a in zip(envs.observation_sizes, envs.action_sizes)]
    target_actors = [Actor(o, a, args.hidden_dim).to(device) for o, a in zip(envs.observation_sizes, envs.action_sizes)]
    for actor, target_actor in zip(actors, target_actors):
        target_actor.load_state_dict(actor.state_dict())
    qf1 = Critics(n_agents, joint_obs_size, joint_action_size, args.hidden_dim).to(device)
    qf2 = Critics(n_agents, joint_obs_size, joint_action_size, args.hidden_dim).to(device)
    qf1_target = Critics(n_agents, joint_obs_size, joint_action_size, args.hidden_dim).to(device)
    qf2_target = Critics(n_agents, joint_obs_size, joint_action_size, args.hidden_dim).to(device)
    qf1_target.load_state_dict(qf1.state_dict())
    qf2_target.load_state_dict(qf2.state_dict())
    # one Adam over all agents' parameters is the same as one Adam per agent (Adam is per-parameter)
    q_optimizer = torch.optim.Adam(list(qf1.parameters()) + list(qf2.parameters()), lr=args.critic_learning_rate)
    actor_optimizer = torch.optim.Adam([p for actor in actors for p in actor.parameters()], lr=args.actor_learning_rate)
    nets = (actors, target_actors, qf1, qf2, qf1_target, qf2_target)
    optimizers = (actor_optimizer, q_optimizer)

    rb = ReplayBuffer(args.buffer_size, joint_obs_size, joint_action_size, n_agents, device)
    start_time = time.time()
    recent_returns = deque(maxlen=100)
    update_index, steps_since_update, next_log_step, next_eval_step = 0, 0, args.log_interval, args.eval_interval

    # TRY NOT TO MODIFY: start the game
    obs = envs.reset(seed=args.seed)
    for global_step in range(0, args.total_timesteps, args.num_envs):
        # ALGO LOGIC: put action logic here
        joint_obs = np.concatenate(obs, 1)
        if global_step < args.learning_starts:
            actions = rng.uniform(-1.0, 1.0, size=(args.num_envs, joint_action_size)).astype(np.float32)
        else:
            with torch.no_grad():
                actions = joint_actions_of(actors, torch.as_tensor(joint_obs, device=device), obs_slices)
                actions = (actions + torch.randn_like(actions) * args.exploration_noise).clamp(-1.0, 1.0)
                actions = actions.cpu().numpy()

        # TRY NOT TO MODIFY: execute the game and log data.
        next_obs, rewards, terminations, truncations, infos = envs.step(
            to_env_actions([actions[:, s] for s in action_slices], envs)
        )
        if "episodes" in infos:  # the mean of the episodes that ended at this step (one per env copy at most)
            episodes = infos["episodes"]
            recent_returns.extend(episodes.team_return)
            writer.add_scalar("charts/episodic_return", episodes.team_return.mean(), global_step)
            writer.add_scalar("charts/episodic_length", episodes.length.mean(), global_step)
            for j, agent in enumerate(envs.agents):
                writer.add_scalar(f"charts/episodic_return/{agent}", episodes.agent_returns[:, j].mean(), global_step)

        # TRY NOT TO MODIFY: save data to replay buffer; the real last observation of finished episodes
        rb.add(joint_obs, np.concatenate(infos["final_observations"], 1), actions, rewards, terminations)
        obs = next_obs

        # ALGO LOGIC: training.
        if global_step + args.num_envs > args.learning_starts:
            steps_since_update += args.num_envs
            while steps_since_update >= args.train_frequency:
                steps_since_update -= args.train_frequency
                metrics = update(rb.sample(args.batch_size, rng), nets, optimizers, obs_slices, action_slices,
                                 args, update_index)
                update_index += 1
                if update_index % 10 == 1:  # log every 10th update, starting with the first
                    for key, values in metrics.items():
                        writer.add_scalar(f"losses/{key}", values.mean().item(), global_step)
                        for j, agent in enumerate(envs.agents):
                            writer.add_scalar(f"losses/{key}/{agent}", values[j].item(), global_step)
                    writer.add_scalar("charts/SPS", int(global_step / (time.time() - start_time)), global_step)

        if args.eval_interval and global_step + args.num_envs >= next_eval_step:
            next_eval_step += args.eval_interval
            eval_return = evaluate(actors, eval_envs, args.eval_episodes, obs_slices, device)
            writer.add_scalar("eval/episodic_return", eval_return, global_step)
        if global_step + args.num_envs >= next_log_step:
            next_log_step += args.log_interval
            recent = np.mean(recent_returns) if recent_returns else float("nan")
            print(f"step {global_step + args.num_envs:>9,}/{args.total_timesteps:,}  "
                  f"SPS {int(global_step / (time.time() - start_time)):>6}  return(last 100 ep) {recent:9.2f}", flush=True)

    if args.save_model:
        model_path = f"runs/{run_name}/{args.exp_name}.cleanrl_model"
        torch.save({
            "algorithm": "mastd3", "args": vars(args), "agents": envs.agents,
            "observation_sizes": envs.observation_sizes, "action_sizes": envs.action_sizes,
            "actors": [actor.state_dict() for actor in actors],
            "qf1": qf1.state_dict(), "qf2": qf2.state_dict(),
        }, model_path)
        print(f"model saved to {model_path}")
        from cleanrl_marl.evaluation import evaluate_checkpoint

        episodic_returns = evaluate_checkpoint(model_path, eval_episodes=args.eval_episodes, seed=args.seed)
        for idx, episodic_return in enumerate(episodic_returns):
            writer.add_scalar("eval/checkpoint_episodic_return", episodic_return, idx)

    envs.close()
    eval_envs.close()
    writer.close()
