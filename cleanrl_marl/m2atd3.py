# docs and experiment results can be found at docs/m2atd3.md
"""M2ATD3: MATD3 whose target mixes each agent's clipped double Q with the mean of every agent's critic (paper Eq. 14)."""
import os
import random
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from cleanrl_marl.buffers import ReplayBuffer, encoder_inputs, keep_freed_memory, slices_of
from cleanrl_marl.checkpoints import policy_from_actors, run_env_options, save_checkpoint
from cleanrl_marl.cli import parse_args
from cleanrl_marl.demonstrations import add_demonstrations
from cleanrl_marl.envs import make_env
from cleanrl_marl.evaluation import Evaluation
from cleanrl_marl.training import Every, RunLog, torch_device


@dataclass
class Args:
    exp_name: str = os.path.basename(__file__)[: -len(".py")]
    """the name of this experiment"""
    seed: int = 1
    """seed of the experiment"""
    torch_deterministic: bool = True
    """if toggled, `torch.backends.cudnn.deterministic=True`"""
    torch_threads: int = 1
    """number of CPU threads torch may use; the env may set its default (tank's encoders gain from a second thread)"""
    cuda: bool = False
    """if toggled, the networks and the updates run on the CUDA device (the replay buffer stays in host memory); an error where there is none"""
    save_model: bool = False
    """whether to save the model (actors, critics, args) into the `runs/{run_name}` folder"""
    capture_video: bool = False
    """whether to save one evaluation episode as a GIF at every evaluation (`runs/{run_name}/videos`, and TensorBoard)"""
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
    scenario: Optional[str] = None
    """tank ids: a scenario workbook (.xlsx) to train on instead of the shipped map (docs/tank.md)"""
    action_mask: bool = False
    """tank ids: apply the paper's action mask (no move into walls; the buffer stores the executed action); the env sets the default (docs/envs.md)"""
    opponent: Optional[str] = None
    """tank_battle: who drives blue: `bot:easy`, `bot:hard`, `pool:DIR` (frozen checkpoints), several comma-separated (a mix), or a curriculum `"bot:easy bot:hard@60000 pool:self@120000"` (from env steps; `pool:self`: this run's checkpoints); None: the task's own bot (docs/tank.md)"""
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
    """the width of the two hidden layers of every actor and critic (the heads, on tank)"""
    encoder_width: int = 64
    """tank ids: the width of the encoder's unit-feature MLP (2 layers) and of its image CNN's output"""
    max_grad_norm: float = 0.5
    """the gradient norm clip of each agent's actor and critics"""
    actor_regularization: float = 0.0
    """weight of openai/maddpg's penalty on the actors' squared pre-tanh outputs (keeps tanh out of saturation)"""
    exploration_noise: float = 0.1
    """the standard deviation of the Gaussian exploration noise (in units of half the action range)"""
    learning_starts: int = 25_600
    """env steps of uniformly random actions before learning starts"""
    train_frequency: int = 100
    """env steps between two updates (each update trains every agent once)"""
    policy_frequency: int = 2
    """the policy delay d: actors and targets are updated every d-th critic update"""
    policy_noise: float = 0.2
    """the standard deviation of the target policy smoothing noise (in units of half the action range)"""
    noise_clip: float = 0.5
    """the clip of the target policy smoothing noise (in units of half the action range)"""
    alpha: float = 0.5
    """the weight of the clipped double Q; 1 - alpha weighs the mean of all agents' critics (Q_avg)"""
    eval_interval: int = 100_000
    """env steps between evaluations of the deterministic policy (0 turns evaluation off)"""
    eval_episodes: int = 10
    """the number of episodes of each evaluation"""
    checkpoint_interval: int = 0
    """env steps between checkpoints in `runs/{run_name}/checkpoints/` (for the Q-bias tool, docs/qbias.md; 0: none)"""
    demonstrations: Optional[str] = None
    """tank ids: a folder of recorded games (.npz, `python -m tank.play --record`): the trained team's transitions go into the replay buffer first (docs/envs.md#demonstrations)"""


class Encoder(nn.Module):
    """The paper's tank encoder (Fig. 11): unit features through a 2-layer MLP, the image through a small CNN.

    `n_features` and `image_shape` come from the env's `observation_layout`: an observation is the
    unit features, then the flattened (channels, height, width) binary image.
    """

    def __init__(self, n_features: int, image_shape, width: int):
        super().__init__()
        self.n_features, self.image_shape = n_features, tuple(image_shape)
        self.units = nn.Sequential(nn.Linear(n_features, width), nn.ReLU(), nn.Linear(width, width), nn.ReLU())
        channels, height, _ = self.image_shape
        cnn_side = ((height - 4) // 3 + 1 - 3) // 2 + 1  # 25 -> 8 -> 3
        # the image rows (and columns) the CNN's output depends on: 22 of 25, the stride leaves the last 3 out
        self.seen_side = ((cnn_side - 1) * 2 + 3 - 1) * 3 + 4
        self.image = nn.Sequential(
            nn.Conv2d(channels, 16, kernel_size=4, stride=3), nn.ReLU(),
            nn.Conv2d(16, 32, kernel_size=3, stride=2), nn.ReLU(),
            nn.Flatten(), nn.Linear(32 * cnn_side * cnn_side, width), nn.ReLU(),
        )
        self.output_size = 2 * width

    def split(self, obs):
        """Flat observations (B, obs) -> unit features (B, F) and images (B, C, H, W), both views of the rows;
        the image cut to the `seen_side` rows and columns that reach the output (the same result, less work)."""
        image = obs[:, self.n_features :].unflatten(1, self.image_shape)
        return obs[:, : self.n_features], image[:, :, : self.seen_side, : self.seen_side]

    def forward(self, obs):
        """`obs`: flat observations (B, obs), or the (unit features, images) pair that `encoder_inputs` makes."""
        units, image = obs if isinstance(obs, tuple) else self.split(obs)
        return torch.cat([self.units(units), self.image(image)], 1)


def make_encoder(obs_size: int, layout, width: int):
    """(encoder, its output size): the tank encoder where the env has an observation layout, else the identity."""
    if layout is None:  # MPE: flat vectors straight into the MLPs
        return nn.Identity(), obs_size
    encoder = Encoder(layout.n_features, layout.image_shape, width)
    return encoder, encoder.output_size


class Actor(nn.Module):
    """One agent's deterministic policy: its own observation -> action in [-1, 1]."""

    def __init__(self, obs_size: int, action_size: int, hidden_dim: int, layout=None, encoder_width: int = 64):
        super().__init__()
        self.encoder, features = make_encoder(obs_size, layout, encoder_width)
        self.fc1 = nn.Linear(features, hidden_dim)
        self.fc2 = nn.Linear(hidden_dim, hidden_dim)
        self.fc_mu = nn.Linear(hidden_dim, action_size)

    def pre_activation(self, x):
        x = F.relu(self.fc1(self.encoder(x)))
        x = F.relu(self.fc2(x))
        return self.fc_mu(x)

    def forward(self, x):
        return torch.tanh(self.pre_activation(x))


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

    Input: the joint observation (B, joint_obs) and, per agent, the joint action its critic is
    asked about (n_agents, B, joint_action). Output: (n_agents, B) Q-values. On tank one encoder
    encodes each tank's observation once per batch, shared by all agents' critics of this set
    (docs/matd3.md#tank); the heads see every tank's encoding and every tank's action.
    """

    def __init__(self, n_agents: int, observation_sizes, joint_action_size: int, hidden_dim: int, layout=None,
                 encoder_width: int = 64):
        super().__init__()
        self.n_agents = n_agents
        self.encoder, features = make_encoder(observation_sizes[0], layout, encoder_width)
        joint_features = sum(observation_sizes) if layout is None else n_agents * features
        self.fc1 = AgentsLinear(n_agents, joint_features + joint_action_size, hidden_dim)
        self.fc2 = AgentsLinear(n_agents, hidden_dim, hidden_dim)
        self.fc3 = AgentsLinear(n_agents, hidden_dim, 1)

    def encode(self, joint_obs):
        """(B, joint_obs) -> (B, joint_features): every agent's observation through the encoder."""
        if isinstance(self.encoder, nn.Identity):
            return joint_obs
        if isinstance(joint_obs, tuple):  # (units (n, B, F), images (n, B, C, H, W)) from `encoder_inputs`
            units, images = joint_obs
            features = self.encoder((units.flatten(0, 1), images.flatten(0, 1)))  # (n * B, features), tank-major
            return features.view(self.n_agents, units.shape[1], -1).transpose(0, 1).flatten(1)
        batch_size = joint_obs.shape[0]  # tank observations all have one size: one row per tank
        return self.encoder(joint_obs.reshape(batch_size * self.n_agents, -1)).reshape(batch_size, -1)

    def heads(self, joint_features, joint_actions):
        x = torch.cat([joint_features.expand(self.n_agents, -1, -1), joint_actions], -1)
        x = F.relu(self.fc1(x))
        x = F.relu(self.fc2(x))
        return self.fc3(x).squeeze(-1)

    def forward(self, joint_obs, joint_actions):
        return self.heads(self.encode(joint_obs), joint_actions)


def smoothed_target_actions(target_actions, policy_noise: float, noise_clip: float):
    """TD3's target policy smoothing: a' = clip(pi'(o') + clip(N(0, sigma^2), -c, c), -1, 1)."""
    noise = (torch.randn_like(target_actions) * policy_noise).clamp(-noise_clip, noise_clip)
    return (target_actions + noise).clamp(-1.0, 1.0)


def m2atd3_target(rewards, terminations, next_q1, next_q2, gamma: float, alpha: float):
    """y_i = r_i + gamma * (alpha * min_j Q'_{i,j}(s', a') + (1 - alpha) * Q_avg(s', a')).

    Q_avg is the mean over all agents k of Q'_{k,1}(s', a'), every agent's critic judging the same
    (s', a'): the other agents act as external critics. All arguments (n_agents, B).
    """
    q_avg = next_q1.mean(0, keepdim=True)
    return rewards + gamma * (1.0 - terminations) * (alpha * torch.min(next_q1, next_q2) + (1.0 - alpha) * q_avg)


def clip_grad_norm_per_agent(critics: Critics, max_norm: float):
    """Clip each agent's heads (its part of the `AgentsLinear` stacks) to `max_norm`, as separate networks
    would be; the tank encoder that the agents' critics share is clipped to `max_norm` on its own."""
    grads = [p.grad for layer in (critics.fc1, critics.fc2, critics.fc3) for p in layer.parameters()]
    norms = torch.stack([g.flatten(1).pow(2).sum(1) for g in grads]).sum(0).sqrt()
    scale = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(scale.view(-1, *([1] * (g.dim() - 1))))
    if not isinstance(critics.encoder, nn.Identity):  # MPE's identity has no parameters
        nn.utils.clip_grad_norm_(critics.encoder.parameters(), max_norm)


def soft_update(net: nn.Module, target: nn.Module, tau: float):
    for param, target_param in zip(net.parameters(), target.parameters()):
        target_param.data.mul_(1.0 - tau).add_(param.data, alpha=tau)


@dataclass
class Networks:
    """What `update` trains: every agent's actor and twin critics, their targets and the optimizers."""

    actors: list
    target_actors: list
    qf1: Critics
    qf2: Critics
    qf1_target: Critics
    qf2_target: Critics
    actor_optimizer: torch.optim.Optimizer
    q_optimizer: torch.optim.Optimizer


def update(batch, nets: Networks, obs_slices, action_slices, args: Args, update_index: int):
    """One M2ATD3 update of every agent: twin critics always, actors and targets every d-th call."""
    obs, next_obs, actions, rewards, terminations = batch
    n_agents = len(nets.actors)
    # what the actors read (per agent) and the critics read (obs, next_obs): on tank each batch's images are
    # laid out once for all the encoders of this update (`encoder_inputs`); MPE's are views of the batch
    agent_obs, obs = encoder_inputs(obs, obs_slices, nets.qf1.encoder)
    next_agent_obs, next_obs = encoder_inputs(next_obs, obs_slices, nets.qf1.encoder)
    with torch.no_grad():
        next_actions = smoothed_target_actions(
            torch.cat([actor(o) for actor, o in zip(nets.target_actors, next_agent_obs)], 1), args.policy_noise,
            args.noise_clip,
        )
        next_actions_all = next_actions.expand(n_agents, -1, -1)
        next_q1 = nets.qf1_target(next_obs, next_actions_all)
        next_q2 = nets.qf2_target(next_obs, next_actions_all)
        target = m2atd3_target(rewards, terminations, next_q1, next_q2, args.gamma, args.alpha)

    actions_all = actions.expand(n_agents, -1, -1)
    qf1_values, qf2_values = nets.qf1(obs, actions_all), nets.qf2(obs, actions_all)
    qf1_loss = F.mse_loss(qf1_values, target, reduction="none").mean(1)  # per agent
    qf2_loss = F.mse_loss(qf2_values, target, reduction="none").mean(1)
    nets.q_optimizer.zero_grad()
    (qf1_loss + qf2_loss).sum().backward()
    clip_grad_norm_per_agent(nets.qf1, args.max_grad_norm)
    clip_grad_norm_per_agent(nets.qf2, args.max_grad_norm)
    nets.q_optimizer.step()
    metrics = {"qf1_loss": qf1_loss.detach(), "qf2_loss": qf2_loss.detach(),
               "qf1_values": qf1_values.detach().mean(1), "qf2_values": qf2_values.detach().mean(1)}

    if update_index % args.policy_frequency == 0:
        # agent i's critic 1 judges agent i's new action, the other agents' actions come from the batch
        pre_activations = [actor.pre_activation(o) for actor, o in zip(nets.actors, agent_obs)]
        policy_actions = [torch.tanh(pre) for pre in pre_activations]
        per_agent_inputs = torch.stack([
            torch.cat([policy_actions[k] if k == i else actions[:, s] for k, s in enumerate(action_slices)], 1)
            for i in range(n_agents)
        ])
        with torch.no_grad():  # the critic is not trained here: its encoder needs no gradient
            features = nets.qf1.encode(obs)
        nets.qf1.requires_grad_(False)  # nor do its heads' weights: the gradient flows through them to the actions
        actor_loss = -nets.qf1.heads(features, per_agent_inputs).mean(1)
        if args.actor_regularization:  # openai/maddpg's 1e-3 * mean(pre-tanh output^2), per agent
            actor_loss = actor_loss + args.actor_regularization * torch.stack([pre.pow(2).mean() for pre in pre_activations])
        nets.actor_optimizer.zero_grad()
        actor_loss.sum().backward()
        nets.qf1.requires_grad_(True)
        for actor in nets.actors:
            nn.utils.clip_grad_norm_(actor.parameters(), args.max_grad_norm)
        nets.actor_optimizer.step()
        for actor, target_actor in zip(nets.actors, nets.target_actors):
            soft_update(actor, target_actor, args.tau)
        soft_update(nets.qf1, nets.qf1_target, args.tau)
        soft_update(nets.qf2, nets.qf2_target, args.tau)
        metrics["actor_loss"] = actor_loss.detach()
    return metrics


if __name__ == "__main__":
    # --env picks the starting defaults (envs.REGISTRY), other flags still win; a bad value is a one-line error
    # (cli.py); the ranges: every script's (training.check_args) and this algorithm's own
    args = parse_args(Args, "m2atd3", positive=("policy_frequency",), non_negative=("policy_noise", "noise_clip"),
                      unit=("alpha",))
    run_name = f"{args.env}__{args.exp_name}__{args.seed}__{int(time.time())}"
    checkpoint_dir = f"runs/{run_name}/checkpoints"  # --checkpoint-interval writes here (--opponent pool:self plays them)

    # TRY NOT TO MODIFY: seeding
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.backends.cudnn.deterministic = args.torch_deterministic
    torch.set_num_threads(args.torch_threads)
    rng = np.random.default_rng(args.seed)
    device = torch_device(args.cuda)  # networks, sampled batches and updates (--cuda without CUDA: an error)
    keep_freed_memory()  # glibc keeps what each update frees instead of faulting it in again at the next (buffers.py)

    # env setup
    env_options = {**run_env_options(vars(args)), "own_checkpoints": checkpoint_dir}  # what a checkpoint records
    envs = make_env(args.env, args.num_envs, **env_options)
    # one episode per copy, the same start states at every evaluation (seed + 10,000): they compare policies only
    evaluation = Evaluation(args.env, args.eval_episodes, args.seed + 10_000, **env_options)
    video_env = (make_env(args.env, 1, **{**env_options, "mpe_backend": "mpe2"}, render_mode="rgb_array")
                 if args.capture_video else None)  # one rendered copy; MPE renders through mpe2 itself
    n_agents, layouts = envs.num_agents, envs.observation_layouts
    obs_slices, action_slices = slices_of(envs.observation_sizes), slices_of(envs.action_sizes)
    joint_action_size = sum(envs.action_sizes)

    def make_actor(j):
        return Actor(envs.observation_sizes[j], envs.action_sizes[j], args.hidden_dim, layouts[j],
                     args.encoder_width).to(device)

    def make_critics():
        return Critics(n_agents, envs.observation_sizes, joint_action_size, args.hidden_dim, layouts[0],
                       args.encoder_width).to(device)

    actors = [make_actor(j) for j in range(n_agents)]
    target_actors = [make_actor(j) for j in range(n_agents)]
    for actor, target_actor in zip(actors, target_actors):
        target_actor.load_state_dict(actor.state_dict())
    qf1, qf2, qf1_target, qf2_target = make_critics(), make_critics(), make_critics(), make_critics()
    qf1_target.load_state_dict(qf1.state_dict())
    qf2_target.load_state_dict(qf2.state_dict())
    # one Adam over all agents' parameters is the same as one Adam per agent (Adam is per-parameter)
    nets = Networks(
        actors, target_actors, qf1, qf2, qf1_target, qf2_target,
        actor_optimizer=torch.optim.Adam([p for actor in actors for p in actor.parameters()], lr=args.actor_learning_rate),
        q_optimizer=torch.optim.Adam(list(qf1.parameters()) + list(qf2.parameters()), lr=args.critic_learning_rate),
    )
    policy = policy_from_actors(actors, device)

    def save_model(path):  # the final model (--save-model) and the periodic checkpoints
        save_checkpoint(path, "m2atd3", args, envs, actors, qf1, {
            "actors": [actor.state_dict() for actor in actors], "qf1": qf1.state_dict(), "qf2": qf2.state_dict(),
        })

    rb = ReplayBuffer.for_envs(args.buffer_size, envs, device)  # each observation once, tank images as bits
    add_demonstrations(rb, envs, args)  # --demonstrations: the recorded games' transitions first
    # TensorBoard (CleanRL's keys) and the terminal; the run folder is made only once the env and the networks
    # exist, so a bad --env leaves nothing behind
    log = RunLog(run_name, args, envs.agents)
    evaluations, checkpoints = Every(args.eval_interval), Every(args.checkpoint_interval)
    update_index, steps_since_update = 0, 0

    # TRY NOT TO MODIFY: start the game
    obs = envs.reset(seed=args.seed)
    for global_step in range(0, args.total_timesteps, args.num_envs):
        steps_done = global_step + args.num_envs  # env steps once this iteration's step is taken
        # ALGO LOGIC: put action logic here
        joint_obs = np.concatenate(obs, 1)
        if global_step < args.learning_starts:
            actions = rng.uniform(-1.0, 1.0, size=(args.num_envs, joint_action_size)).astype(np.float32)
        else:
            with torch.no_grad():
                obs_tensor = torch.as_tensor(joint_obs, device=device)  # every actor on its agent's observation
                actions = torch.cat([actor(obs_tensor[:, s]) for actor, s in zip(actors, obs_slices)], 1)
                actions = (actions + torch.randn_like(actions) * args.exploration_noise).clamp(-1.0, 1.0)
                actions = actions.cpu().numpy()

        # TRY NOT TO MODIFY: execute the game and log data.
        next_obs, rewards, terminations, truncations, infos = envs.step([actions[:, s] for s in action_slices])
        log.episodes(infos, global_step)  # charts/episodic_return, _length: the episodes that ended at this step

        # TRY NOT TO MODIFY: save data to replay buffer: the executed actions (after any action mask) and
        # the real next observation (the last one of an episode that ended, not the next episode's first)
        rb.add(joint_obs, np.concatenate(infos["real_next_observations"], 1), np.concatenate(infos["executed_actions"], 1),
               rewards, terminations, episode_ended=np.all(terminations | truncations, axis=1))
        obs = next_obs

        # ALGO LOGIC: training.
        if steps_done > args.learning_starts:
            steps_since_update += args.num_envs
            while steps_since_update >= args.train_frequency:
                steps_since_update -= args.train_frequency
                metrics = update(rb.sample(args.batch_size, rng), nets, obs_slices, action_slices, args, update_index)
                update_index += 1
                if update_index % 10 == 1:  # every 10th update from the first: small event files, smooth curves
                    log.losses(metrics, global_step)  # losses/{key}, per agent too, and charts/SPS

        if evaluations(steps_done):  # eval/episodic_return of the deterministic policy (and a GIF, --capture-video);
            log.evaluation(policy, evaluation, video_env, global_step, steps_done)  # tank battle: win rates too
        if checkpoints(steps_done):
            save_model(f"{checkpoint_dir}/step_{steps_done}.cleanrl_model")
        log.progress(steps_done, global_step)  # a line on the terminal every --log-interval env steps

    if args.save_model:
        model_path = f"runs/{run_name}/{args.exp_name}.cleanrl_model"
        save_model(model_path)
        print(f"model saved to {model_path}")

    envs.close()
    evaluation.close()
    log.close()
