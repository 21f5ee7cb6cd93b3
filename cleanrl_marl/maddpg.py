# docs and experiment results can be found at docs/maddpg.md
"""MADDPG (Lowe et al. 2017): one centralised critic per agent, decentralised deterministic actors."""
import dataclasses
import math
import os
import random
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from cleanrl_marl.buffers import SeedReplayBuffers, encoder_inputs, keep_freed_memory, slices_of
from cleanrl_marl.checkpoints import OneSeed, policy_from_actors, run_env_options, save_checkpoint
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
    num_seeds: int = 1
    """independent runs trained at once in this process, seeds `seed`, `seed + 1`, ...: each with its own networks, buffer, env copies and run folder, all stacked on a seed axis (docs/matd3.md#many-seeds)"""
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
    """the id of the environment (simple_spread, simple_speaker_listener, tank_scoring, tank_battle, tank_people_battle, or a PettingZoo module path)"""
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
    """tank_battle, tank_people_battle: who drives blue: `bot:easy`, `bot:hard`, `bot:rush`, `bot:defend`, `pool:DIR` (frozen checkpoints), several comma-separated (a mix), or a curriculum `"bot:easy bot:hard@60000 pool:self@120000"` (from env steps; `pool:self`: this run's checkpoints); None: the task's own bot (docs/tank.md)"""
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
    eval_interval: int = 100_000
    """env steps between evaluations of the deterministic policy (0 turns evaluation off)"""
    eval_episodes: int = 10
    """the number of episodes of each evaluation"""
    checkpoint_interval: int = 0
    """env steps between checkpoints in `runs/{run_name}/checkpoints/` (for the Q-bias tool, docs/qbias.md; 0: none)"""
    demonstrations: Optional[str] = None
    """tank ids: a folder of recorded games (.npz, `python -m tank.play --record`): the trained team's transitions go into the replay buffer first (docs/envs.md#demonstrations)"""


# Every network holds one copy per seed of the run (--num-seeds), stacked on a leading seed axis: a layer maps
# (seeds, B, in) to (seeds, B, out) with seed k's own weights, drawn from seed k's generator in the order its
# run alone draws them, so seed k's networks are the ones it gets alone. Read without the seed axis, the code
# below is the algorithm of one run.
def seed_generators(seeds):
    """One torch generator per seed: its networks' initial weights and its noise."""
    return [torch.Generator().manual_seed(seed) for seed in seeds]


def drawn_as_torch_does(generator, weight_shape):
    """(weight, bias) drawn as `nn.Linear` / `nn.Conv2d` draw theirs (Kaiming-uniform weight, then the bias)."""
    weight = nn.init.kaiming_uniform_(torch.empty(weight_shape), a=math.sqrt(5), generator=generator)
    bound = 1.0 / math.sqrt(math.prod(weight_shape[1:]))
    return weight, torch.empty(weight_shape[0]).uniform_(-bound, bound, generator=generator)


class SeedLinear(nn.Module):
    """A linear layer per seed, applied together: (seeds, B, in) -> (seeds, B, out)."""

    def __init__(self, generators, in_features: int, out_features: int):
        super().__init__()
        weights, biases = zip(*[drawn_as_torch_does(g, (out_features, in_features)) for g in generators])
        self.weight = nn.Parameter(torch.stack(weights).transpose(1, 2).contiguous())  # (seeds, in, out)
        self.bias = nn.Parameter(torch.stack(biases).unsqueeze(1))  # (seeds, 1, out)

    def forward(self, x):
        return torch.baddbmm(self.bias, x, self.weight)


class SeedConv2d(nn.Module):
    """A 2-D convolution per seed, applied together as one grouped convolution: (N, seeds * in, H, W) ->
    (N, seeds * out, H', W'), each seed's channels side by side."""

    def __init__(self, generators, in_channels: int, out_channels: int, kernel_size: int, stride: int):
        super().__init__()
        weights, biases = zip(*[drawn_as_torch_does(g, (out_channels, in_channels, kernel_size, kernel_size))
                                for g in generators])
        self.weight, self.bias = nn.Parameter(torch.stack(weights)), nn.Parameter(torch.stack(biases))
        self.stride = stride

    def forward(self, x):
        return F.conv2d(x, self.weight.flatten(0, 1), self.bias.flatten(), self.stride, groups=len(self.weight))


class Encoder(nn.Module):
    """The paper's tank encoder (Fig. 11): unit features through a 2-layer MLP, the image through a small CNN.

    `n_features` and `image_shape` come from the env's `observation_layout`: an observation is the
    unit features, then the flattened (channels, height, width) binary image.
    """

    def __init__(self, generators, n_features: int, image_shape, width: int):
        super().__init__()
        self.n_features, self.image_shape = n_features, tuple(image_shape)
        self.units = nn.Sequential(SeedLinear(generators, n_features, width), nn.ReLU(),
                                   SeedLinear(generators, width, width), nn.ReLU())
        channels, height, _ = self.image_shape
        cnn_side = ((height - 4) // 3 + 1 - 3) // 2 + 1  # 25 -> 8 -> 3
        # the image rows (and columns) the CNN's output depends on: 22 of 25, the stride leaves the last 3 out
        self.seen_side = ((cnn_side - 1) * 2 + 3 - 1) * 3 + 4
        self.conv1 = SeedConv2d(generators, channels, 16, kernel_size=4, stride=3)
        self.conv2 = SeedConv2d(generators, 16, 32, kernel_size=3, stride=2)
        self.image_fc = SeedLinear(generators, 32 * cnn_side * cnn_side, width)
        self.output_size = 2 * width

    def split(self, obs):
        """Flat observations (seeds, B, obs) -> unit features (seeds, B, F) and images (seeds, B, C, H, W), views of
        the rows; the image cut to the `seen_side` rows and columns that reach the output (the same result, less work)."""
        image = obs[..., self.n_features :].unflatten(-1, self.image_shape)
        return obs[..., : self.n_features], image[..., : self.seen_side, : self.seen_side]

    def image(self, images):
        """Images (B, seeds * C, H, W), each seed's channels side by side -> (seeds, B, width)."""
        x = F.relu(self.conv2(F.relu(self.conv1(images))))
        x = x.unflatten(1, (len(self.conv2.weight), -1)).flatten(2).transpose(0, 1)  # (seeds, B, 32 * 3 * 3)
        return F.relu(self.image_fc(x))

    def forward(self, obs):
        """`obs`: flat observations (seeds, B, obs), or the (unit features, images) pair that `encoder_inputs` makes."""
        if isinstance(obs, tuple):
            units, images = obs
        else:
            units, images = self.split(obs)
            images = images.transpose(0, 1).flatten(1, 2)  # (B, seeds * C, H, W)
        return torch.cat([self.units(units), self.image(images)], -1)


def make_encoder(generators, obs_size: int, layout, width: int):
    """(encoder, its output size): the tank encoder where the env has an observation layout, else the identity."""
    if layout is None:  # MPE: flat vectors straight into the MLPs
        return nn.Identity(), obs_size
    encoder = Encoder(generators, layout.n_features, layout.image_shape, width)
    return encoder, encoder.output_size


class Actor(nn.Module):
    """One agent's deterministic policy: its own observation -> action in [-1, 1]; (seeds, B, obs) -> (seeds, B, act)."""

    def __init__(self, obs_size: int, action_size: int, hidden_dim: int, layout=None, encoder_width: int = 64,
                 generators=None):
        super().__init__()
        generators = generators or [torch.default_generator]  # one seed, from torch's global generator
        self.encoder, features = make_encoder(generators, obs_size, layout, encoder_width)
        self.fc1 = SeedLinear(generators, features, hidden_dim)
        self.fc2 = SeedLinear(generators, hidden_dim, hidden_dim)
        self.fc_mu = SeedLinear(generators, hidden_dim, action_size)

    def pre_activation(self, x):
        x = F.relu(self.fc1(self.encoder(x)))
        x = F.relu(self.fc2(x))
        return self.fc_mu(x)

    def forward(self, x):
        return torch.tanh(self.pre_activation(x))


class AgentsLinear(nn.Module):
    """Per seed, `n_agents` independent linear layers applied together: (seeds, n_agents, B, in) -> (seeds, n_agents, B, out)."""

    def __init__(self, generators, n_agents: int, in_features: int, out_features: int):
        super().__init__()
        bound = 1.0 / np.sqrt(in_features)  # nn.Linear's default initialisation, per agent
        weights, biases = zip(*[(torch.empty(n_agents, in_features, out_features).uniform_(-bound, bound, generator=g),
                                 torch.empty(n_agents, 1, out_features).uniform_(-bound, bound, generator=g))
                                for g in generators])
        self.weight, self.bias = nn.Parameter(torch.stack(weights)), nn.Parameter(torch.stack(biases))

    def forward(self, x):
        y = torch.baddbmm(self.bias.flatten(0, 1), x.flatten(0, 1), self.weight.flatten(0, 1))
        return y.unflatten(0, self.weight.shape[:2])


class Critics(nn.Module):
    """Every agent's centralised Q-network, one per agent, evaluated in one batched pass.

    Input: the joint observation (seeds, B, joint_obs) and, per agent, the joint action its critic is
    asked about (seeds, n_agents, B, joint_action). Output: (seeds, n_agents, B) Q-values. On tank one encoder
    encodes each tank's observation once per batch, shared by all agents' critics of this set
    (docs/matd3.md#tank); the heads see every tank's encoding and every tank's action.
    """

    def __init__(self, n_agents: int, observation_sizes, joint_action_size: int, hidden_dim: int, layout=None,
                 encoder_width: int = 64, generators=None):
        super().__init__()
        generators = generators or [torch.default_generator]  # one seed, from torch's global generator
        self.n_agents = n_agents
        self.encoder, features = make_encoder(generators, observation_sizes[0], layout, encoder_width)
        joint_features = sum(observation_sizes) if layout is None else n_agents * features
        self.fc1 = AgentsLinear(generators, n_agents, joint_features + joint_action_size, hidden_dim)
        self.fc2 = AgentsLinear(generators, n_agents, hidden_dim, hidden_dim)
        self.fc3 = AgentsLinear(generators, n_agents, hidden_dim, 1)

    def encode(self, joint_obs):
        """(seeds, B, joint_obs) -> (seeds, B, joint_features): every agent's observation through the encoder."""
        if isinstance(self.encoder, nn.Identity):
            return joint_obs
        if isinstance(joint_obs, tuple):  # (units (seeds, n, B, F), images (n, B, seeds * C, H, W)), `encoder_inputs`
            units, images = joint_obs
            features = self.encoder((units.flatten(1, 2), images.flatten(0, 1)))  # (seeds, n * B, features), tank-major
            return features.unflatten(1, (self.n_agents, -1)).transpose(1, 2).flatten(2)
        seeds, batch_size = joint_obs.shape[:2]  # tank observations all have one size: one row per tank
        return self.encoder(joint_obs.reshape(seeds, batch_size * self.n_agents, -1)).reshape(seeds, batch_size, -1)

    def heads(self, joint_features, joint_actions):
        x = torch.cat([joint_features.unsqueeze(1).expand(-1, self.n_agents, -1, -1), joint_actions], -1)
        x = F.relu(self.fc1(x))
        x = F.relu(self.fc2(x))
        return self.fc3(x).squeeze(-1)

    def forward(self, joint_obs, joint_actions):
        return self.heads(self.encode(joint_obs), joint_actions)


def seed_noise(generators, shape, device):
    """Standard normal noise (seeds, *shape), seed k's from its own generator, as its run alone draws it."""
    return torch.stack([torch.randn(shape, generator=g) for g in generators]).to(device)


def maddpg_target(rewards, terminations, next_q, gamma: float):
    """y_i = r_i + gamma * Q'_i(s', a'), a' = every agent's target action; all arguments (seeds, n_agents, B)."""
    return rewards + gamma * (1.0 - terminations) * next_q


def clip_grad_norm_per_network(parameters, max_norm: float, network_dims: int = 1):
    """Clip each network's gradient to `max_norm`, as `nn.utils.clip_grad_norm_` clips one network: the networks
    are the slices along the first `network_dims` axes of the stacked `parameters` (1: each seed's; 2: each
    seed's each agent's)."""
    grads = [p.grad for p in parameters]
    norms = torch.stack([g.flatten(network_dims).pow(2).sum(-1) for g in grads]).sum(0).sqrt()
    scale = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(scale.view(*scale.shape, *([1] * (g.dim() - network_dims))))


def clip_grad_norm_per_agent(critics: Critics, max_norm: float):
    """Clip each agent's heads (its part of the `AgentsLinear` stacks) to `max_norm`, as separate networks
    would be; the tank encoder that the agents' critics share is clipped to `max_norm` on its own."""
    clip_grad_norm_per_network([p for layer in (critics.fc1, critics.fc2, critics.fc3) for p in layer.parameters()],
                               max_norm, network_dims=2)
    if not isinstance(critics.encoder, nn.Identity):  # MPE's identity has no parameters
        clip_grad_norm_per_network(list(critics.encoder.parameters()), max_norm)


def soft_update(net: nn.Module, target: nn.Module, tau: float):
    for param, target_param in zip(net.parameters(), target.parameters()):
        target_param.data.mul_(1.0 - tau).add_(param.data, alpha=tau)


@dataclass
class Networks:
    """What `update` trains: every agent's actor and critic, their targets and the optimizers."""

    actors: list
    target_actors: list
    qf: Critics
    qf_target: Critics
    actor_optimizer: torch.optim.Optimizer
    q_optimizer: torch.optim.Optimizer


def update(batch, nets: Networks, obs_slices, action_slices, args: Args):
    """One MADDPG update of every agent of every seed: critic, actor, then targets."""
    obs, next_obs, actions, rewards, terminations = batch
    n_agents = len(nets.actors)
    # what the actors read (per agent) and the critics read (obs, next_obs): on tank each batch's images are
    # laid out once for all the encoders of this update (`encoder_inputs`); MPE's are views of the batch
    agent_obs, obs = encoder_inputs(obs, obs_slices, nets.qf.encoder)
    next_agent_obs, next_obs = encoder_inputs(next_obs, obs_slices, nets.qf.encoder)
    with torch.no_grad():
        next_actions = torch.cat([actor(o) for actor, o in zip(nets.target_actors, next_agent_obs)], -1)
        next_q = nets.qf_target(next_obs, next_actions.unsqueeze(1).expand(-1, n_agents, -1, -1))
        target = maddpg_target(rewards, terminations, next_q, args.gamma)

    actions_all = actions.unsqueeze(1).expand(-1, n_agents, -1, -1)
    qf_values = nets.qf(obs, actions_all)
    qf_loss = F.mse_loss(qf_values, target, reduction="none").mean(-1)  # per seed and agent
    nets.q_optimizer.zero_grad()
    qf_loss.sum().backward()
    clip_grad_norm_per_agent(nets.qf, args.max_grad_norm)
    nets.q_optimizer.step()

    # agent i's critic judges agent i's new action, the other agents' actions come from the batch
    pre_activations = [actor.pre_activation(o) for actor, o in zip(nets.actors, agent_obs)]
    policy_actions = [torch.tanh(pre) for pre in pre_activations]
    per_agent_inputs = torch.stack([
        torch.cat([policy_actions[k] if k == i else actions[..., s] for k, s in enumerate(action_slices)], -1)
        for i in range(n_agents)
    ], 1)
    with torch.no_grad():  # the critic is not trained here: its encoder needs no gradient
        features = nets.qf.encode(obs)
    nets.qf.requires_grad_(False)  # nor do its heads' weights: the gradient flows through them to the actions
    actor_loss = -nets.qf.heads(features, per_agent_inputs).mean(-1)
    if args.actor_regularization:  # openai/maddpg's 1e-3 * mean(pre-tanh output^2), per seed and agent
        actor_loss = actor_loss + args.actor_regularization * torch.stack(
            [pre.pow(2).mean((1, 2)) for pre in pre_activations], 1)
    nets.actor_optimizer.zero_grad()
    actor_loss.sum().backward()
    nets.qf.requires_grad_(True)
    for actor in nets.actors:
        clip_grad_norm_per_network(list(actor.parameters()), args.max_grad_norm)
    nets.actor_optimizer.step()
    for actor, target_actor in zip(nets.actors, nets.target_actors):
        soft_update(actor, target_actor, args.tau)
    soft_update(nets.qf, nets.qf_target, args.tau)
    return {"qf1_loss": qf_loss.detach(), "qf1_values": qf_values.detach().mean(-1), "actor_loss": actor_loss.detach()}


if __name__ == "__main__":
    # --env picks the starting defaults (envs.REGISTRY), other flags still win; a bad value is a one-line error
    # (cli.py); the ranges: every script's (training.check_args) and this algorithm's own
    args = parse_args(Args, "maddpg")  # MADDPG adds no ranges of its own
    # --num-seeds K: K runs, seeds args.seed, args.seed + 1, ..., each with its own args, run folder and checkpoints
    seed_args = [dataclasses.replace(args, seed=args.seed + k) for k in range(args.num_seeds)]
    run_names = [f"{a.env}__{a.exp_name}__{a.seed}__{int(time.time())}" for a in seed_args]
    checkpoint_dirs = [f"runs/{name}/checkpoints" for name in run_names]  # --checkpoint-interval (pool:self plays them)

    # TRY NOT TO MODIFY: seeding
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.backends.cudnn.deterministic = args.torch_deterministic
    torch.set_num_threads(args.torch_threads)
    rngs = [np.random.default_rng(a.seed) for a in seed_args]  # each seed's random actions and sampled batches
    generators = seed_generators([a.seed for a in seed_args])  # each seed's initial weights and noise
    device = torch_device(args.cuda)  # networks, sampled batches and updates (--cuda without CUDA: an error)
    keep_freed_memory()  # glibc keeps what each update frees instead of faulting it in again at the next (buffers.py)

    # env setup: each seed's num_envs copies in turn, one group per seed
    env_options = run_env_options(vars(args))  # what a checkpoint records
    envs = make_env(args.env, args.num_seeds * args.num_envs, **env_options, own_checkpoints=checkpoint_dirs,
                    groups=args.num_seeds)
    # one episode per copy, the same start states at every evaluation (seed + 10,000): they compare policies only
    evaluations_of_seeds = [Evaluation(args.env, args.eval_episodes, a.seed + 10_000, **env_options,
                                       own_checkpoints=folder) for a, folder in zip(seed_args, checkpoint_dirs)]
    video_envs = [make_env(args.env, 1, **{**env_options, "mpe_backend": "mpe2"}, own_checkpoints=folder,
                           render_mode="rgb_array") if args.capture_video else None
                  for folder in checkpoint_dirs]  # one rendered copy per seed; MPE renders through mpe2 itself
    n_agents, layouts = envs.num_agents, envs.observation_layouts
    obs_slices, action_slices = slices_of(envs.observation_sizes), slices_of(envs.action_sizes)
    joint_action_size = sum(envs.action_sizes)

    def make_actor(j):
        return Actor(envs.observation_sizes[j], envs.action_sizes[j], args.hidden_dim, layouts[j],
                     args.encoder_width, generators).to(device)

    def make_critics():
        return Critics(n_agents, envs.observation_sizes, joint_action_size, args.hidden_dim, layouts[0],
                       args.encoder_width, generators).to(device)

    actors = [make_actor(j) for j in range(n_agents)]
    target_actors = [make_actor(j) for j in range(n_agents)]
    for actor, target_actor in zip(actors, target_actors):
        target_actor.load_state_dict(actor.state_dict())
    qf, qf_target = make_critics(), make_critics()
    qf_target.load_state_dict(qf.state_dict())
    # one Adam over all agents' (and seeds') parameters is the same as one Adam per agent (Adam is per-parameter)
    nets = Networks(
        actors, target_actors, qf, qf_target,
        actor_optimizer=torch.optim.Adam([p for actor in actors for p in actor.parameters()], lr=args.actor_learning_rate),
        q_optimizer=torch.optim.Adam(qf.parameters(), lr=args.critic_learning_rate),
    )

    def seed_policy(k):  # seed k's deterministic policy, its actors as its run alone has them
        return policy_from_actors([OneSeed(actor, k) for actor in actors], device)

    def save_model(path, k):  # seed k's final model (--save-model) and periodic checkpoints
        own_actors, own_qf = [OneSeed(actor, k) for actor in actors], OneSeed(qf, k)
        save_checkpoint(path, "maddpg", seed_args[k], envs, own_actors, own_qf, {
            "actors": [actor.module.state_dict() for actor in own_actors], "qf": own_qf.module.state_dict(),
        })

    # one buffer per seed, each observation once, tank images as bits
    rb = SeedReplayBuffers.for_envs(args.buffer_size, envs, args.num_seeds, device)
    add_demonstrations(rb, envs, args)  # --demonstrations: the recorded games' transitions first, every seed's
    # TensorBoard (CleanRL's keys) and the terminal, a log per seed; the run folders are made only once the env
    # and the networks exist, so a bad --env leaves nothing behind
    copies = [(k * args.num_envs, (k + 1) * args.num_envs) if args.num_seeds > 1 else None for k in range(args.num_seeds)]
    logs = [RunLog(name, a, envs.agents, c) for name, a, c in zip(run_names, seed_args, copies)]
    evaluations, checkpoints = Every(args.eval_interval), Every(args.checkpoint_interval)
    update_index, steps_since_update = 0, 0

    # TRY NOT TO MODIFY: start the game
    obs = envs.reset(seed=[a.seed for a in seed_args])
    for global_step in range(0, args.total_timesteps, args.num_envs):
        steps_done = global_step + args.num_envs  # env steps once this iteration's step is taken (per seed)
        # ALGO LOGIC: put action logic here
        joint_obs = np.concatenate(obs, 1)
        if global_step < args.learning_starts:
            actions = np.concatenate([rng.uniform(-1.0, 1.0, size=(args.num_envs, joint_action_size)).astype(np.float32)
                                      for rng in rngs])
        else:
            with torch.no_grad():  # every actor on its agent's observation, (seeds, num_envs, ...)
                obs_tensor = torch.as_tensor(joint_obs, device=device).unflatten(0, (args.num_seeds, -1))
                actions = torch.cat([actor(obs_tensor[..., s]) for actor, s in zip(actors, obs_slices)], -1)
                noise = seed_noise(generators, actions.shape[1:], device)
                actions = (actions + noise * args.exploration_noise).clamp(-1.0, 1.0)
                actions = actions.flatten(0, 1).cpu().numpy()

        # TRY NOT TO MODIFY: execute the game and log data.
        next_obs, rewards, terminations, truncations, infos = envs.step([actions[:, s] for s in action_slices])
        for log in logs:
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
                metrics = update(rb.sample(args.batch_size, rngs), nets, obs_slices, action_slices, args)
                update_index += 1
                if update_index % 10 == 1:  # every 10th update from the first: small event files, smooth curves
                    for k, log in enumerate(logs):  # losses/{key}, per agent too, and charts/SPS
                        log.losses({key: value[k] for key, value in metrics.items()}, global_step)

        evaluate, checkpoint = evaluations(steps_done), checkpoints(steps_done)
        for k, log in enumerate(logs):
            if evaluate:  # eval/episodic_return of the deterministic policy (and a GIF, --capture-video); tank battle: win rates too
                log.evaluation(seed_policy(k), evaluations_of_seeds[k], video_envs[k], global_step, steps_done)
            if checkpoint:
                save_model(f"{checkpoint_dirs[k]}/step_{steps_done}.cleanrl_model", k)
            log.progress(steps_done, global_step)  # a line on the terminal every --log-interval env steps

    if args.save_model:
        for k, name in enumerate(run_names):
            model_path = f"runs/{name}/{args.exp_name}.cleanrl_model"
            save_model(model_path, k)
            print(f"model saved to {model_path}")

    envs.close()
    for evaluation in evaluations_of_seeds:
        evaluation.close()
    for log in logs:
        log.close()
