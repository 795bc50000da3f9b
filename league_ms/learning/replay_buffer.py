"""Replay buffers for SAC: one per lifted operator, shared by all its ground instances.

LEAGUE (Sec. III-B) shares the replay buffer of Pick(peg1) and Pick(peg2): both are the lifted
operator Pick with the same EXTRACT observation layout, so their experience is interchangeable and
pooling it speeds up learning and generalisation. The buffer also outlives a curriculum round:
when Alg. 1 trains Pick again on new failure states, the old transitions are still there.

Every transition records which ground instance produced it (`instance`, an index into
`buffer.instances`), which costs one int per row and lets diagnostics and tests see the sharing.
Storage is a set of preallocated tensors on `device`; sampling uses the buffer's own generator so
that a checkpointed buffer resumes with the same sample stream.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, NamedTuple

import torch

from league_ms.symbolic.structs import GroundOperator, LiftedOperator


class ReplayBufferError(ValueError):
    """A transition or a restored state does not fit the buffer (names the buffer and field)."""


class ReplayBatch(NamedTuple):
    """A sampled minibatch; `terminated` is float (1.0 = no bootstrap), `instance` is long."""

    obs: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor
    instance: torch.Tensor


def operator_key(operator: LiftedOperator | GroundOperator | str) -> str:
    """The name under which a lifted operator's buffer is kept: `Pick(?object - peg)`.

    The signature is part of the key so that two domains with different `Pick`s never share rows.
    """
    if isinstance(operator, GroundOperator):
        operator = operator.operator
    return str(operator)


class ReplayBuffer:
    """A circular transition buffer of fixed `capacity` holding batched tensors."""

    _FIELDS = ("obs", "action", "reward", "next_obs", "terminated", "instance")

    def __init__(
        self,
        capacity: int,
        obs_dim: int,
        act_dim: int,
        device: str | torch.device = "cpu",
        operator: str = "",
        seed: int = 0,
    ) -> None:
        if capacity <= 0:
            raise ReplayBufferError(f"replay buffer {operator!r}: capacity must be > 0")
        self.capacity = int(capacity)
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self.device = torch.device(device)
        self.operator = operator
        self.instances: list[str] = []
        self.ptr = 0
        self.size = 0
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(seed)
        self.obs = torch.zeros(capacity, obs_dim, device=self.device)
        self.action = torch.zeros(capacity, act_dim, device=self.device)
        self.reward = torch.zeros(capacity, device=self.device)
        self.next_obs = torch.zeros(capacity, obs_dim, device=self.device)
        self.terminated = torch.zeros(capacity, device=self.device)
        self.instance = torch.zeros(capacity, dtype=torch.long, device=self.device)

    def __len__(self) -> int:
        return self.size

    def instance_id(self, ground: GroundOperator | str) -> int:
        """Index of a ground instance (`Pick(peg1)`), registering it on first use."""
        label = str(ground)
        if label not in self.instances:
            self.instances.append(label)
        return self.instances.index(label)

    def add(
        self,
        obs: torch.Tensor,
        action: torch.Tensor,
        reward: torch.Tensor,
        next_obs: torch.Tensor,
        terminated: torch.Tensor,
        instance: int | torch.Tensor = 0,
    ) -> None:
        """Append N transitions ([N, ...] each); `next_obs` must be the true s_{t+1} (final_obs)."""
        n = obs.shape[0]
        for name, t, shape in (
            ("obs", obs, (n, self.obs_dim)),
            ("action", action, (n, self.act_dim)),
            ("reward", reward, (n,)),
            ("next_obs", next_obs, (n, self.obs_dim)),
            ("terminated", terminated, (n,)),
        ):
            if tuple(t.shape) != shape:
                raise ReplayBufferError(
                    f"replay buffer {self.operator!r}: {name} has shape {tuple(t.shape)}, "
                    f"expected {shape}"
                )
        inst = torch.as_tensor(instance, dtype=torch.long, device=self.device).expand(n)
        rows = [obs, action, reward, next_obs, terminated, inst]
        skip = max(0, n - self.capacity)  # only the newest `capacity` rows can survive,
        rows = [r[skip:] for r in rows]  # placed where row-by-row writes would have put them
        idx = (self.ptr + skip + torch.arange(n - skip, device=self.device)) % self.capacity
        for name, value in zip(self._FIELDS, rows, strict=True):
            store = getattr(self, name)
            store[idx] = value.to(device=self.device, dtype=store.dtype)
        self.ptr = (self.ptr + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int, device: str | torch.device | None = None) -> ReplayBatch:
        """Uniform sample with replacement, moved to `device` (the learner's)."""
        if self.size == 0:
            raise ReplayBufferError(f"replay buffer {self.operator!r} is empty; cannot sample")
        idx = torch.randint(
            0, self.size, (batch_size,), generator=self.generator, device=self.device
        )
        out = (getattr(self, name)[idx] for name in self._FIELDS)
        if device is not None and torch.device(device) != self.device:
            out = (t.to(device, non_blocking=True) for t in out)
        return ReplayBatch(*out)

    def instance_counts(self) -> torch.Tensor:
        """How many stored transitions each registered ground instance contributed."""
        return torch.bincount(self.instance[: self.size], minlength=len(self.instances))

    def state_dict(self) -> dict[str, Any]:
        """Only the filled rows are saved, so a young 1M-row buffer checkpoints small."""
        return {
            "operator": self.operator,
            "capacity": self.capacity,
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "ptr": self.ptr,
            "size": self.size,
            "instances": list(self.instances),
            "generator": self.generator.get_state(),
            **{name: getattr(self, name)[: self.size].cpu() for name in self._FIELDS},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for key in ("capacity", "obs_dim", "act_dim"):
            if int(state[key]) != getattr(self, key):
                raise ReplayBufferError(
                    f"replay buffer {self.operator!r}: saved {key} {state[key]} does not match "
                    f"this buffer's {getattr(self, key)}"
                )
        size = int(state["size"])
        for name in self._FIELDS:
            getattr(self, name)[:size] = state[name].to(self.device)
        self.ptr = int(state["ptr"])
        self.size = size
        self.instances = list(state["instances"])
        self.generator.set_state(state["generator"].cpu())


class OperatorBuffers:
    """The replay buffers of a curriculum run, one per lifted operator, created on first use."""

    def __init__(self, capacity: int, device: str | torch.device = "cpu", seed: int = 0) -> None:
        self.capacity = capacity
        self.device = torch.device(device)
        self.seed = seed
        self._buffers: dict[str, ReplayBuffer] = {}

    def __iter__(self) -> Iterator[str]:
        return iter(self._buffers)

    def __len__(self) -> int:
        return len(self._buffers)

    def get(
        self, operator: LiftedOperator | GroundOperator | str, obs_dim: int, act_dim: int
    ) -> ReplayBuffer:
        """The buffer of `operator`'s lifted operator: Pick(peg1) and Pick(peg2) share one."""
        key = operator_key(operator)
        buf = self._buffers.get(key)
        if buf is None:
            buf = ReplayBuffer(
                self.capacity, obs_dim, act_dim, self.device, key, self.seed + len(self._buffers)
            )
            self._buffers[key] = buf
        elif (buf.obs_dim, buf.act_dim) != (obs_dim, act_dim):
            raise ReplayBufferError(
                f"replay buffer {key!r} stores obs_dim={buf.obs_dim}, act_dim={buf.act_dim}; "
                f"asked for obs_dim={obs_dim}, act_dim={act_dim}"
            )
        return buf

    def state_dict(self) -> dict[str, Any]:
        return {key: buf.state_dict() for key, buf in self._buffers.items()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self._buffers = {}
        for key, sub in state.items():
            buf = self.get(key, int(sub["obs_dim"]), int(sub["act_dim"]))
            if buf.capacity != int(sub["capacity"]):
                buf = ReplayBuffer(int(sub["capacity"]), buf.obs_dim, buf.act_dim, self.device, key)
                self._buffers[key] = buf
            buf.load_state_dict(sub)
