"""Double DQN over a discrete action set: the HRL baseline's high-level (primitive) policy.

MAPLE (Nasiriany et al. 2022) learns which primitive to call with a discrete policy head; here
the whole high-level action (which primitive, with which objects, or which atomic move) is one
of a fixed, enumerated set, so a Q network with one output per choice suffices:

    target = r + gamma * (1 - terminated) * Q_target(s', argmax_a Q(s', a))     (double DQN)
    loss   = Huber(Q(s, a) - target)

with a Polyak-averaged target network and epsilon-greedy exploration from the learner's own
generator (reproducible). Transitions live in league_ms.learning.replay_buffer.ReplayBuffer with
the action index stored as a 1-vector (exact in float32 for any realistic set size).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torch.nn import functional as F

from league_ms.learning.networks import mlp
from league_ms.learning.replay_buffer import ReplayBatch


@dataclass
class DQNConfig:
    """Q-learning hyper-parameters (filled from league_ms.baselines.config.HRLConfig)."""

    hidden: tuple[int, ...] = (256, 256)
    gamma: float = 0.95
    """Discount per decision."""
    lr: float = 3e-4
    tau: float = 0.01
    """Polyak factor of the target network."""
    seed: int = 0


class DQN:
    """A Q network with one output per discrete action, its target copy and Adam."""

    def __init__(
        self, obs_dim: int, n_actions: int, cfg: DQNConfig | None = None, device: Any = "cpu"
    ) -> None:
        self.cfg = cfg = cfg or DQNConfig()
        self.obs_dim, self.n_actions = obs_dim, n_actions
        self.device = torch.device(device)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg.seed)
            self.q = mlp(obs_dim, n_actions, cfg.hidden).to(self.device)
        self.q_target = mlp(obs_dim, n_actions, cfg.hidden).to(self.device)
        self.q_target.load_state_dict(self.q.state_dict())
        self.q_target.requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.q.parameters(), lr=cfg.lr)
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(cfg.seed)
        self.num_updates = 0
        self.decisions = 0
        """High-level decisions taken in training (drives the epsilon schedule)."""

    @torch.no_grad()
    def act(
        self, obs: torch.Tensor, epsilon: float = 0.0, valid: torch.Tensor | None = None
    ) -> torch.Tensor:
        """[N] long actions: greedy, or uniformly random with probability `epsilon`."""
        obs = obs.to(self.device)
        q = self.q(obs)
        if valid is not None:
            q = q.masked_fill(~valid.to(self.device), float("-inf"))
        greedy = q.argmax(-1)
        if epsilon <= 0.0:
            return greedy
        n = obs.shape[0]
        rand = torch.randint(0, self.n_actions, (n,), generator=self.generator, device=self.device)
        explore = torch.rand(n, generator=self.generator, device=self.device) < epsilon
        return torch.where(explore, rand, greedy)

    def random_actions(self, n: int) -> torch.Tensor:
        return torch.randint(0, self.n_actions, (n,), generator=self.generator, device=self.device)

    def update(self, batch: ReplayBatch) -> float:
        obs, act, rew, nxt, term = (
            t.to(self.device)
            for t in (batch.obs, batch.action, batch.reward, batch.next_obs, batch.terminated)
        )
        a = act[:, 0].long()
        with torch.no_grad():
            best = self.q(nxt).argmax(-1, keepdim=True)
            next_q = self.q_target(nxt).gather(1, best)[:, 0]
            target = rew + self.cfg.gamma * (1.0 - term) * next_q
        q = self.q(obs).gather(1, a[:, None])[:, 0]
        loss = F.smooth_l1_loss(q, target)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        with torch.no_grad():
            torch._foreach_lerp_(
                list(self.q_target.parameters()), list(self.q.parameters()), self.cfg.tau
            )
        self.num_updates += 1
        return float(loss.detach())

    def state_dict(self) -> dict[str, Any]:
        return {
            "obs_dim": self.obs_dim,
            "n_actions": self.n_actions,
            "q": self.q.state_dict(),
            "q_target": self.q_target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "generator": self.generator.get_state(),
            "num_updates": self.num_updates,
            "decisions": self.decisions,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        got = (int(state["obs_dim"]), int(state["n_actions"]))
        if got != (self.obs_dim, self.n_actions):
            raise ValueError(
                f"DQN state is for obs_dim={got[0]}, n_actions={got[1]}; this learner has "
                f"obs_dim={self.obs_dim}, n_actions={self.n_actions}"
            )
        self.q.load_state_dict(state["q"])
        self.q_target.load_state_dict(state["q_target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"].cpu())
        self.num_updates = int(state["num_updates"])
        self.decisions = int(state["decisions"])
