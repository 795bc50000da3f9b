"""The peer of `league-ms bench learn`: SAC and PPO updates written in plain torch, the way a
CleanRL-style script writes them (two separate critic MLPs, one optimiser per network,
sequential critic-then-actor backward passes, a Python loop for the Polyak update)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


class ReferenceSAC:
    """The plain-torch SAC update a CleanRL-style script would write (the baseline)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int], device: str) -> None:
        def net(i: int, o: int) -> nn.Sequential:
            layers: list[nn.Module] = []
            for h in hidden:
                layers += [nn.Linear(i, h), nn.ReLU()]
                i = h
            return nn.Sequential(*layers, nn.Linear(i, o)).to(device)

        self.act_dim = act_dim
        self.actor = net(obs_dim, 2 * act_dim)
        self.q1, self.q2 = net(obs_dim + act_dim, 1), net(obs_dim + act_dim, 1)
        self.q1_t, self.q2_t = net(obs_dim + act_dim, 1), net(obs_dim + act_dim, 1)
        self.q1_t.load_state_dict(self.q1.state_dict())
        self.q2_t.load_state_dict(self.q2.state_dict())
        self.q_opt = torch.optim.Adam([*self.q1.parameters(), *self.q2.parameters()], lr=3e-4)
        self.pi_opt = torch.optim.Adam(self.actor.parameters(), lr=3e-4)
        self.log_alpha = torch.zeros(1, requires_grad=True, device=device)
        self.a_opt = torch.optim.Adam([self.log_alpha], lr=3e-4)

    def _sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.actor(obs).split(self.act_dim, -1)
        log_std = -5 + 3.5 * (torch.tanh(log_std) + 1)
        normal = torch.distributions.Normal(mean, log_std.exp())
        u = normal.rsample()
        a = torch.tanh(u)
        logp = (normal.log_prob(u) - torch.log(1 - a.pow(2) + 1e-6)).sum(-1)
        return a, logp

    def update(self, obs, act, rew, nobs, term) -> None:  # type: ignore[no-untyped-def]
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            na, nlogp = self._sample(nobs)
            x = torch.cat([nobs, na], -1)
            nq = torch.min(self.q1_t(x), self.q2_t(x)).view(-1) - alpha * nlogp
            target = rew + 0.99 * (1 - term) * nq
        x = torch.cat([obs, act], -1)
        q_loss = ((self.q1(x).view(-1) - target) ** 2).mean() + (
            (self.q2(x).view(-1) - target) ** 2
        ).mean()
        self.q_opt.zero_grad()
        q_loss.backward()
        self.q_opt.step()
        pa, logp = self._sample(obs)
        x = torch.cat([obs, pa], -1)
        pi_loss = (alpha * logp - torch.min(self.q1(x), self.q2(x)).view(-1)).mean()
        self.pi_opt.zero_grad()
        pi_loss.backward()
        self.pi_opt.step()
        a_loss = (-self.log_alpha.exp() * (logp.detach() - self.act_dim)).mean()
        self.a_opt.zero_grad()
        a_loss.backward()
        self.a_opt.step()
        for net, tgt in ((self.q1, self.q1_t), (self.q2, self.q2_t)):
            for p, tp in zip(net.parameters(), tgt.parameters(), strict=True):
                tp.data.copy_(0.005 * p.data + 0.995 * tp.data)


class ReferencePPO:
    """CleanRL's continuous-action PPO minibatch step (tanh MLPs, one Adam, grad clipping)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int], device: str) -> None:
        def net(i: int, o: int) -> nn.Sequential:
            layers: list[nn.Module] = []
            for h in hidden:
                layers += [nn.Linear(i, h), nn.Tanh()]
                i = h
            return nn.Sequential(*layers, nn.Linear(i, o)).to(device)

        self.actor_mean, self.critic = net(obs_dim, act_dim), net(obs_dim, 1)
        self.logstd = nn.Parameter(torch.full((1, act_dim), -0.5, device=device))
        self.params = [*self.actor_mean.parameters(), *self.critic.parameters(), self.logstd]
        self.opt = torch.optim.Adam(self.params, lr=3e-4, eps=1e-5)

    def update(self, obs, act, old_logp, adv, ret) -> None:  # type: ignore[no-untyped-def]
        mean = self.actor_mean(obs)
        dist = torch.distributions.Normal(mean, self.logstd.expand_as(mean).exp())
        logp = dist.log_prob(act).sum(1)
        ratio = (logp - old_logp).exp()
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        pg = torch.max(-adv * ratio, -adv * torch.clamp(ratio, 0.8, 1.2)).mean()
        v_loss = 0.5 * ((self.critic(obs).view(-1) - ret) ** 2).mean()
        loss = pg - 0.0 * dist.entropy().sum(1).mean() + 0.5 * v_loss
        self.opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(self.params, 0.5)
        self.opt.step()


# --------------------------------------------------------------------------- throughput
