from __future__ import annotations

import math

import torch
from torch import distributions as D
from torch.nn import functional as F

from league_ms.learning.networks import (
    DiagGaussianActor,
    EnsembleMLP,
    QEnsemble,
    RunningMeanStd,
    TanhGaussianActor,
)


def test_ensemble_members_are_independent_mlps() -> None:
    torch.manual_seed(0)
    net = EnsembleMLP(3, 6, 2, (8, 8))
    x = torch.randn(5, 6)
    out = net(x)
    assert out.shape == (3, 5, 2)
    for e in range(3):
        h = x
        for i, layer in enumerate(net.layers):
            h = h @ layer.weight[e] + layer.bias[e, 0]
            if i < len(net.layers) - 1:
                h = F.relu(h)
        torch.testing.assert_close(out[e], h)
    assert not torch.allclose(out[0], out[1])  # members are initialised differently


def test_detached_critic_passes_gradient_to_the_input_only() -> None:
    q = QEnsemble(4, 2, (16,), num_members=2)
    act = torch.randn(7, 2, requires_grad=True)
    q(torch.randn(7, 4), act, detach_params=True).sum().backward()
    assert act.grad is not None and act.grad.abs().sum() > 0
    assert all(p.grad is None for p in q.parameters())


def test_tanh_gaussian_log_prob_matches_torch_distributions() -> None:
    torch.manual_seed(1)
    actor = TanhGaussianActor(3, 2, (16,))
    obs = torch.randn(256, 3)
    gen = torch.Generator().manual_seed(5)
    action, logp, mean_action = actor.sample(obs, gen)
    assert action.abs().max() < 1 and mean_action.shape == (256, 2)
    mean, log_std = actor(obs)
    assert log_std.min() >= -5 and log_std.max() <= 2
    dist = D.TransformedDistribution(
        D.Independent(D.Normal(mean, log_std.exp()), 1), [D.TanhTransform(cache_size=1)]
    )
    # recover the pre-squash sample for a stable reference log-prob
    gen = torch.Generator().manual_seed(5)
    u = mean + log_std.exp() * torch.randn(mean.shape, generator=gen)
    ref = dist.base_dist.log_prob(u) - dist.transforms[0].log_abs_det_jacobian(
        u, torch.tanh(u)
    ).sum(-1)
    torch.testing.assert_close(logp, ref, atol=1e-4, rtol=1e-4)


def test_diag_gaussian_log_prob_and_entropy() -> None:
    mean, log_std = torch.randn(10, 3), torch.randn(10, 3) * 0.3
    a = torch.randn(10, 3)
    ref = D.Independent(D.Normal(mean, log_std.exp()), 1)
    torch.testing.assert_close(DiagGaussianActor.log_prob(mean, log_std, a), ref.log_prob(a))
    torch.testing.assert_close(DiagGaussianActor.entropy(log_std), ref.entropy())


def test_running_mean_std_matches_the_full_data() -> None:
    torch.manual_seed(2)
    rms = RunningMeanStd(4)
    chunks = [torch.randn(n, 4) * 3 + 1 for n in (1, 17, 64, 5)]
    for c in chunks:
        rms.update(c)
    data = torch.cat(chunks)
    torch.testing.assert_close(rms.mean, data.mean(0), atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(rms.var, data.var(0, unbiased=False), atol=1e-3, rtol=1e-3)
    z = rms(data)
    assert z.abs().max() <= rms.clip
    assert math.isclose(float(z.mean()), 0.0, abs_tol=1e-3)
