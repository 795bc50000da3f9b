"""What every baseline shares with the LEAGUE loop: state, metrics records, checkpoints, policies.

A baseline runner has the signature of league_ms.methods (`run(cfg, run, resume, progress)`),
returns a `BaselineState` (round, env_steps, converged, wall_s like CurriculumState) and writes the
same metrics records as league_ms.league.curriculum, so plots and reports read every method alike:

- "round": after each round of `curriculum.train_steps` env steps of training, with `step` (env
  steps so far, the budget's unit), the training episodes' mean task progress and success rate;
- "eval": every `eval.every_rounds` rounds, `GoalEvaluation.record()` on the training goal with
  the fixed evaluation seeds.

Checkpoints are atomic (league_ms.learning.checkpoint) and record how many metrics lines existed,
so a resumed run truncates what was logged after its last checkpoint, as the curriculum does.
The trained policy is also written on its own (`policy.ckpt`, small) for evaluations.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import torch

from league_ms.league.evaluation import GoalEvaluation
from league_ms.league.runs import RunDir, RunError
from league_ms.learning.checkpoint import load_checkpoint, save_checkpoint
from league_ms.learning.vec_env import StepResult

POLICY_FILE = "policy.ckpt"
POLICY_KIND = "baseline-policy"


@dataclass
class BaselineState:
    """Progress of a baseline run (the fields train_main and the sweep read), checkpointed."""

    round: int = 0
    env_steps: int = 0
    """Simulator steps of training (and of any setup such as CRL's ladder); evaluation is free."""
    episodes: int = 0
    """Training episodes finished."""
    converged: bool = False
    wall_s: float = 0.0
    metrics_lines: int = 0


class EpisodeLog:
    """Finished training episodes of one round: their final task progress, success and tags."""

    def __init__(self) -> None:
        self.progress: list[float] = []
        self.success: list[bool] = []
        self.tags: list[int] = []

    def add(self, progress: torch.Tensor, success: torch.Tensor, tag: torch.Tensor) -> None:
        self.progress += progress.float().cpu().tolist()
        self.success += success.bool().cpu().tolist()
        self.tags += tag.long().cpu().tolist()

    def add_untagged(self, progress: torch.Tensor, success: torch.Tensor) -> None:
        self.add(progress, success, torch.zeros(len(progress), dtype=torch.long))

    def __len__(self) -> int:
        return len(self.progress)

    def summary(self) -> dict[str, float]:
        n = max(len(self.progress), 1)
        return {
            "progress_mean": sum(self.progress) / n,
            "success_rate": sum(self.success) / n,
        }


class RecordingEnv:
    """A BatchedEnv passed through, logging the episodes that end (FlatTaskEnv info keys).

    `on_done(tags, success)` (optional) sees every batch of finished episodes; CRL moves its
    curriculum with it. Seeded resets are shifted by `seed_offset` (training seeds kept apart
    from the evaluation seeds).
    """

    def __init__(
        self, env: Any, log: EpisodeLog, on_done: Any = None, seed_offset: int = 0
    ) -> None:
        self.inner, self.log, self.on_done = env, log, on_done
        self.seed_offset = seed_offset
        for name in ("num_envs", "obs_dim", "act_dim", "device", "action_low", "action_high"):
            setattr(self, name, getattr(env, name))

    def reset(self, seed: int | None = None) -> torch.Tensor:
        return self.inner.reset(None if seed is None else seed + self.seed_offset)

    def step(self, action: torch.Tensor) -> StepResult:
        result = self.inner.step(action)
        done = result.info["done"]
        if bool(done.any()):
            tags = result.info["start_tag"][done]
            success = result.info["success"][done]
            self.log.add(result.info["progress"][done], success, tags)
            if self.on_done is not None:
                self.on_done(tags, success)
        return result

    def close(self) -> None:
        self.inner.close()


def round_record(
    state: BaselineState, log: EpisodeLog, trained: list[str], **extra: Any
) -> dict[str, Any]:
    """A "round" metrics record with the curriculum's keys (skills/failures empty: no skills)."""
    return {
        "kind": "round",
        "round": state.round,
        "step": state.env_steps,
        "episodes": state.episodes,
        **log.summary(),
        "training_episodes": len(log),
        "skills": {},
        "failures": {},
        "trained": trained,
        "wall_s": round(state.wall_s, 2),
        **extra,
    }


def log_eval(run: RunDir, state: BaselineState, ev: GoalEvaluation) -> dict[str, Any]:
    record = {"kind": "eval", "round": state.round, "step": state.env_steps, **ev.record()}
    run.log(record)
    return record


def eval_due(cfg: Any, state: BaselineState) -> bool:
    every = cfg.eval.every_rounds
    return bool(every) and state.round % every == 0


def out_of_budget(cfg: Any, state: BaselineState) -> bool:
    cur = cfg.curriculum
    return state.env_steps >= cur.budget_steps or state.round >= cur.max_rounds


# ------------------------------------------------------------------------------------------
# Checkpoints and policies


def save_state(run: RunDir, kind: str, state: BaselineState, payload: dict[str, Any]) -> None:
    """Atomically checkpoint `state` + `payload` (learners, buffers, ...) as the run's latest."""
    state.metrics_lines = run.metrics_line_count()
    body = {
        "state": dataclasses.asdict(state),
        "torch_rng": torch.get_rng_state(),
        **payload,
    }
    save_checkpoint(run.latest_checkpoint, body, kind)


def load_state(run: RunDir, kind: str) -> tuple[BaselineState, dict[str, Any]]:
    """(state, payload) of the run's latest checkpoint; metrics after it are dropped."""
    if not run.latest_checkpoint.is_file():
        raise RunError(f"{run.path}: no checkpoint to resume from ({run.latest_checkpoint})")
    data = load_checkpoint(run.latest_checkpoint, kind)
    state = BaselineState(**data.pop("state"))
    torch.set_rng_state(data.pop("torch_rng"))
    run.truncate_metrics(state.metrics_lines)
    return state, data


def save_policy(run: RunDir, method: str, algorithm: str, learner: Any, **meta: Any) -> None:
    """The trained policy alone (no replay buffer): what evaluations and reports load."""
    from league_ms.learning.training import config_dict

    payload = {
        "method": method,
        "algorithm": algorithm,
        "obs_dim": learner.obs_dim,
        "learner": learner.state_dict(),
        "config": config_dict(learner.cfg),
        **meta,
    }
    save_checkpoint(run.path / POLICY_FILE, payload, POLICY_KIND)


def config_from_dict(cls: type, data: dict[str, Any]) -> Any:
    """A learner config dataclass back from `config_dict` (lists become tuples again)."""
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


def load_policy(run: RunDir, device: Any = "cpu") -> dict[str, Any]:
    path = run.path / POLICY_FILE
    if not path.is_file():
        raise RunError(f"{run.path}: no trained policy ({POLICY_FILE} is missing)")
    return load_checkpoint(path, POLICY_KIND, map_location=device)


def fresh_metrics(run: RunDir) -> None:
    """Start a run's metrics from scratch (a run that is not resumed owns no earlier records)."""
    run.truncate_metrics(0)
