"""Policy and value networks for SAC and PPO, written for speed on a 2-core CPU as well as on GPU.

The twin (or N) critics of SAC are one `EnsembleMLP`: every layer holds the weights of all
members stacked as [E, in, out] and runs as a single `torch.baddbmm`, so a twin-Q forward and
backward costs one kernel per layer instead of two, and one optimiser sees a handful of tensors
instead of twice as many. Layers can run on detached weights (`detach_params=True`), which lets
the actor's loss back-propagate through the critic without writing critic gradients; that is what
allows SAC to do its critic, actor and temperature losses in one backward pass.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import torch
from torch import nn
from torch.nn import functional as F

_LOG2 = math.log(2.0)


def mlp(
    in_dim: int,
    out_dim: int,
    hidden: Sequence[int],
    activation: type[nn.Module] = nn.ReLU,
) -> nn.Sequential:
    """A plain MLP: Linear -> activation for each hidden size, then a linear output layer."""
    layers: list[nn.Module] = []
    last = in_dim
    for h in hidden:
        layers += [nn.Linear(last, h), activation()]
        last = h
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


class EnsembleLinear(nn.Module):
    """E independent linear layers evaluated as one batched matmul: [E, B, in] -> [E, B, out].

    Initialised member by member like `nn.Linear` (uniform in +-1/sqrt(in)).
    """

    def __init__(self, num_members: int, in_dim: int, out_dim: int) -> None:
        super().__init__()
        bound = 1.0 / math.sqrt(in_dim)
        self.weight = nn.Parameter(
            torch.empty(num_members, in_dim, out_dim).uniform_(-bound, bound)
        )
        self.bias = nn.Parameter(torch.empty(num_members, 1, out_dim).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor, detach_params: bool = False) -> torch.Tensor:
        w, b = (
            (self.weight.detach(), self.bias.detach())
            if detach_params
            else (self.weight, self.bias)
        )
        return torch.baddbmm(b, x, w)


class EnsembleMLP(nn.Module):
    """E MLPs with identical shapes evaluated together; input [B, in] (shared) or [E, B, in]."""

    def __init__(self, num_members: int, in_dim: int, out_dim: int, hidden: Sequence[int]) -> None:
        super().__init__()
        self.num_members = num_members
        dims = [in_dim, *hidden, out_dim]
        self.layers = nn.ModuleList(
            EnsembleLinear(num_members, a, b) for a, b in itertools.pairwise(dims)
        )

    def forward(self, x: torch.Tensor, detach_params: bool = False) -> torch.Tensor:
        if x.ndim == 2:
            x = x.unsqueeze(0).expand(self.num_members, *x.shape)
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            x = layer(x, detach_params)
            if i < last:
                x = F.relu(x)
        return x


class QEnsemble(nn.Module):
    """E state-action value functions Q_e(s, a) -> [E, B], fused into one `EnsembleMLP`."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int], num_members: int = 2):
        super().__init__()
        self.net = EnsembleMLP(num_members, obs_dim + act_dim, 1, hidden)

    def forward(
        self, obs: torch.Tensor, act: torch.Tensor, detach_params: bool = False
    ) -> torch.Tensor:
        return self.net(torch.cat([obs, act], dim=-1), detach_params).squeeze(-1)


class TanhGaussianActor(nn.Module):
    """SAC's policy: a Gaussian over pre-squash actions, tanh-squashed into [-1, 1].

    log_std is squashed into [log_std_min, log_std_max] with a tanh (CleanRL / ManiSkill
    baseline), which keeps gradients alive at the bounds unlike a hard clamp.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int],
        log_std_min: float = -5.0,
        log_std_max: float = 2.0,
    ) -> None:
        super().__init__()
        self.trunk = mlp(obs_dim, 2 * act_dim, hidden)
        self.act_dim = act_dim
        self.log_std_min = log_std_min
        self.log_std_max = log_std_max

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.trunk(obs).split(self.act_dim, dim=-1)
        log_std = self.log_std_min + 0.5 * (self.log_std_max - self.log_std_min) * (
            torch.tanh(log_std) + 1.0
        )
        return mean, log_std

    def sample(
        self, obs: torch.Tensor, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Reparameterised sample -> (action in [-1,1], log pi(action|obs) [B], tanh(mean)).

        The tanh correction uses log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), which is
        exact and does not blow up when |u| is large.
        """
        mean, log_std = self(obs)
        std = log_std.exp()
        eps = torch.randn(mean.shape, generator=generator, device=mean.device, dtype=mean.dtype)
        u = mean + std * eps
        log_prob = (-0.5 * eps.square() - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        log_prob = log_prob - (2.0 * (_LOG2 - u - F.softplus(-2.0 * u))).sum(-1)
        return torch.tanh(u), log_prob, torch.tanh(mean)


class DiagGaussianActor(nn.Module):
    """PPO's policy: a state-dependent mean with a state-independent learned log std."""

    def __init__(
        self, obs_dim: int, act_dim: int, hidden: Sequence[int], init_log_std: float = -0.5
    ) -> None:
        super().__init__()
        self.mean = mlp(obs_dim, act_dim, hidden, activation=nn.Tanh)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(init_log_std)))
        _orthogonal_init(self.mean, out_gain=0.01)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean = self.mean(obs)
        return mean, self.log_std.expand_as(mean)

    @staticmethod
    def log_prob(mean: torch.Tensor, log_std: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        z = (action - mean) * torch.exp(-log_std)
        return (-0.5 * z.square() - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)

    @staticmethod
    def entropy(log_std: torch.Tensor) -> torch.Tensor:
        return (log_std + 0.5 * (1.0 + math.log(2 * math.pi))).sum(-1)


class ValueNet(nn.Module):
    """V(s) -> [B] for PPO."""

    def __init__(self, obs_dim: int, hidden: Sequence[int]) -> None:
        super().__init__()
        self.net = mlp(obs_dim, 1, hidden, activation=nn.Tanh)
        _orthogonal_init(self.net, out_gain=1.0)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs).squeeze(-1)


def _orthogonal_init(net: nn.Sequential, out_gain: float) -> None:
    """CleanRL's PPO init: orthogonal sqrt(2) hidden layers, a small-gain output layer."""
    linears = [m for m in net if isinstance(m, nn.Linear)]
    for i, layer in enumerate(linears):
        nn.init.orthogonal_(layer.weight, out_gain if i == len(linears) - 1 else math.sqrt(2))
        nn.init.zeros_(layer.bias)


class RunningMeanStd(nn.Module):
    """Observation normaliser with batched (Chan et al.) mean/variance updates, kept as buffers.

    Buffers travel with `state_dict`, so a resumed or loaded skill normalises exactly as before.
    """

    def __init__(self, dim: int, clip: float = 10.0, epsilon: float = 1e-8) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.tensor(1e-4))
        self.clip = clip
        self.epsilon = epsilon

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        x = x.reshape(-1, self.mean.shape[0]).to(self.mean.dtype)
        batch_mean = x.mean(0)
        batch_var = x.var(0, unbiased=False)
        n = torch.tensor(float(x.shape[0]), device=x.device)
        delta = batch_mean - self.mean
        total = self.count + n
        self.mean += delta * n / total
        m2 = self.var * self.count + batch_var * n + delta.square() * self.count * n / total
        self.var.copy_(m2 / total)
        self.count.copy_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        z = (x - self.mean) / torch.sqrt(self.var + self.epsilon)
        return z.clamp(-self.clip, self.clip)
