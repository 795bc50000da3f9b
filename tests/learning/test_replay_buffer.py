from __future__ import annotations

from pathlib import Path

import pytest
import torch

from league_ms.learning.checkpoint import load_checkpoint, save_checkpoint
from league_ms.learning.replay_buffer import OperatorBuffers, ReplayBuffer, ReplayBufferError
from league_ms.symbolic.structs import (
    LiftedAtom,
    LiftedOperator,
    Object,
    Predicate,
    Type,
    Variable,
)

PEG = Type("peg")
HOLE = Type("hole")
X, H = Variable("?object", PEG), Variable("?hole", HOLE)
HOLDING = Predicate("Holding", (PEG,))
HANDEMPTY = LiftedAtom(Predicate("HandEmpty", ()), ())
PICK = LiftedOperator("Pick", (X,), {HANDEMPTY}, {HOLDING(X)}, {HANDEMPTY})
PLACE = LiftedOperator("Place", (X, H), {HOLDING(X)}, {HANDEMPTY}, {HOLDING(X)})
PEG1, PEG2 = Object("peg1", PEG), Object("peg2", PEG)


def _rows(start: int, n: int, obs_dim: int = 3, act_dim: int = 2):
    ids = torch.arange(start, start + n, dtype=torch.float32)
    return (
        ids[:, None].expand(n, obs_dim).clone(),
        ids[:, None].expand(n, act_dim).clone(),
        ids.clone(),
        ids[:, None].expand(n, obs_dim) + 0.5,
        (ids % 2 == 0).float(),
    )


def test_add_wraps_around_and_keeps_the_newest_rows() -> None:
    buf = ReplayBuffer(5, 3, 2)
    buf.add(*_rows(0, 3))
    buf.add(*_rows(3, 4))
    assert (len(buf), buf.ptr) == (5, 2)
    # rows 0 and 1 were overwritten by 5 and 6, in ring order
    assert buf.reward.tolist() == [5, 6, 2, 3, 4]
    assert torch.equal(buf.next_obs[:, 0], buf.reward + 0.5)
    buf.add(*_rows(10, 12))  # more than the capacity in one call
    assert buf.reward.tolist() == [18, 19, 20, 21, 17]  # as if written row by row
    assert (len(buf), buf.ptr) == (5, 4)


def test_sample_draws_consistent_rows_on_the_requested_device() -> None:
    buf = ReplayBuffer(100, 3, 2, seed=1)
    buf.add(*_rows(0, 40))
    batch = buf.sample(64, device="cpu")
    assert batch.obs.shape == (64, 3) and batch.action.shape == (64, 2)
    assert torch.equal(batch.obs[:, 0], batch.reward)  # one row per index, fields aligned
    assert torch.equal(batch.next_obs[:, 0], batch.reward + 0.5)
    assert batch.reward.max() < 40  # only filled rows
    assert torch.equal(batch.terminated, (batch.reward % 2 == 0).float())


def test_shape_mismatch_and_empty_sample_are_refused() -> None:
    buf = ReplayBuffer(10, 3, 2, operator="Pick(?object - peg)")
    obs, _, rew, nxt, term = _rows(0, 4)
    with pytest.raises(
        ReplayBufferError, match=r"Pick\(\?object - peg\).*action has shape \(4, 3\)"
    ):
        buf.add(obs, obs, rew, nxt, term)
    with pytest.raises(ReplayBufferError, match="empty"):
        buf.sample(8)


def test_one_buffer_per_lifted_operator_shared_by_its_ground_instances() -> None:
    buffers = OperatorBuffers(capacity=50)
    pick1, pick2 = PICK.ground([PEG1]), PICK.ground([PEG2])
    buf = buffers.get(pick1, 3, 2)
    assert buffers.get(pick2, 3, 2) is buf
    assert buffers.get(PICK, 3, 2) is buf
    place = buffers.get(PLACE, 4, 2)
    assert place is not buf and len(buffers) == 2
    buf.add(*_rows(0, 6), instance=buf.instance_id(pick1))
    buf.add(*_rows(6, 4), instance=buf.instance_id(pick2))
    assert buf.instances == ["Pick(peg1)", "Pick(peg2)"]
    assert buf.instance_counts().tolist() == [6, 4]
    with pytest.raises(ReplayBufferError, match="stores obs_dim=3"):
        buffers.get(pick1, 5, 2)


def test_per_env_instance_tags() -> None:
    buf = ReplayBuffer(20, 3, 2)
    buf.add(*_rows(0, 4), instance=torch.tensor([0, 1, 1, 0]))
    assert buf.instance[:4].tolist() == [0, 1, 1, 0]


def test_checkpoint_round_trip_restores_rows_and_sample_stream(tmp_path: Path) -> None:
    buffers = OperatorBuffers(capacity=8, seed=4)
    buf = buffers.get(PICK, 3, 2)
    buf.add(*_rows(0, 11), instance=buf.instance_id(PICK.ground([PEG2])))
    buf.sample(5)  # advance the generator: the restored one must continue from here
    save_checkpoint(tmp_path / "buffers.ckpt", buffers.state_dict(), kind="replay-buffers")

    restored = OperatorBuffers(capacity=8)
    restored.load_state_dict(load_checkpoint(tmp_path / "buffers.ckpt", kind="replay-buffers"))
    copy = restored.get(PICK, 3, 2)
    for name in ReplayBuffer._FIELDS:
        assert torch.equal(getattr(copy, name), getattr(buf, name)), name
    assert (copy.ptr, copy.size, copy.instances) == (buf.ptr, buf.size, buf.instances)
    a, b = buf.sample(16), copy.sample(16)
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    copy.add(*_rows(100, 1))
    buf.add(*_rows(100, 1))
    assert torch.equal(copy.reward, buf.reward)


def test_load_into_a_buffer_of_another_shape_is_refused() -> None:
    buf = ReplayBuffer(8, 3, 2, operator="Pick")
    buf.add(*_rows(0, 3))
    other = ReplayBuffer(8, 4, 2, operator="Pick")
    with pytest.raises(ReplayBufferError, match="saved obs_dim 3 does not match this buffer's 4"):
        other.load_state_dict(buf.state_dict())
