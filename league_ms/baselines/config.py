"""Typed hyper-parameters of the baselines (paper Sec. IV-C) that LeagueConfig does not carry.

Everything the baselines share with LEAGUE comes from the run's `LeagueConfig`: the budget
(`curriculum.budget_steps`), the round size (`curriculum.train_steps` env steps of training per
round), `curriculum.max_rounds`, the SAC learner (`sac`), the skill horizon H
(`execution.horizon`) and the evaluation (`eval`). What only a baseline needs lives here.

Where it is read from (`baselines_config`): a `baselines` field of the LeagueConfig if that
class has one; else `baselines.yaml` in the run directory (a sweep writes it from its
`baselines:` section); else the defaults below.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

BASELINES_FILE = "baselines.yaml"
"""Per-run baseline config next to config.yaml (see the module docstring)."""


@dataclass(frozen=True)
class FlatConfig:
    """The plan-free RL baselines' episodes (SAC, CRL, HRL) on the full task."""

    reward: Literal["staged", "normalized"] = "staged"
    """"staged": completed oracle-plan stages + the current stage's R_psi (the paper's staged
    reward, in [0, L]); "normalized": the same divided by the plan length L (= task progress)."""
    steps_per_stage: int | None = None
    """Episode time limit per oracle-plan stage (None: the skills' horizon H), so a flat episode
    gets as many env steps as LEAGUE's skills get for the same plan."""

    def __post_init__(self) -> None:
        if self.steps_per_stage is not None and self.steps_per_stage < 1:
            raise ValueError(f"steps_per_stage must be >= 1, got {self.steps_per_stage}")


@dataclass(frozen=True)
class CRLConfig:
    """Curriculum RL: reverse curriculum over the oracle plan's subgoal states."""

    ladder_episodes: int = 8
    """Scripted oracle executions whose stage-start states form the start-state ladder (their
    env steps count towards the budget)."""
    collect_horizon: int = 150
    """Scripted-skill steps allowed per plan stage while recording the ladder."""
    threshold: float = 0.5
    """Move the start one stage back once this fraction of recent episodes from the current
    rung reached the goal ..."""
    window: int = 10
    """... over the last this many episodes started from that rung."""
    replay_prob: float = 0.2
    """Probability that a reset samples an easier (already passed) rung instead of the current."""

    def __post_init__(self) -> None:
        if self.ladder_episodes < 1:
            raise ValueError(f"ladder_episodes must be >= 1, got {self.ladder_episodes}")
        if not 0.0 < self.threshold <= 1.0:
            raise ValueError(f"threshold must be in (0, 1], got {self.threshold}")
        if self.window < 1:
            raise ValueError(f"window must be >= 1, got {self.window}")
        if not 0.0 <= self.replay_prob < 1.0:
            raise ValueError(f"replay_prob must be in [0, 1), got {self.replay_prob}")


@dataclass(frozen=True)
class HRLConfig:
    """MAPLE-style hierarchical RL: a discrete high-level policy over primitives."""

    atomic_repeat: int = 4
    """Env steps an atomic action (one of 8 fixed 5-DoF moves) is held for."""
    atomic_step: float = 0.25
    """Magnitude of an atomic move in normalised 5-DoF units (0.25 = 2.5 cm per step)."""
    affordance_weight: float = 0.1
    """Weight of the affordance reward: the share of the current oracle stage's objects among
    the chosen primitive's arguments (MAPLE's affordance score, targets from the oracle plan)."""
    gamma: float = 0.95
    """Discount per high-level decision (semi-MDP: one primitive call is one step)."""
    hidden: tuple[int, ...] = (256, 256)
    """Hidden layers of the Q network."""
    lr: float = 3e-4
    batch_size: int = 128
    buffer_size: int = 100_000
    """Replay capacity in decisions."""
    learning_starts: int = 64
    """Decisions of uniformly random primitives before the Q network acts and learns."""
    updates_per_decision: float = 1.0
    target_tau: float = 0.01
    """Polyak factor of the target Q network."""
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_decay_decisions: int = 2000
    """Epsilon-greedy exploration decays linearly from eps_start to eps_end over this many."""

    def __post_init__(self) -> None:
        for name in ("atomic_repeat", "batch_size", "buffer_size", "eps_decay_decisions"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not 0.0 < self.atomic_step <= 1.0:
            raise ValueError(f"atomic_step must be in (0, 1], got {self.atomic_step}")
        if not 0.0 <= self.eps_end <= self.eps_start <= 1.0:
            raise ValueError(
                f"need 0 <= eps_end <= eps_start <= 1, got {self.eps_end}, {self.eps_start}"
            )


@dataclass(frozen=True)
class SymbMPConfig:
    """Symb+MP: the plan executed open loop by scripted skills behind the motion primitive."""

    approach: Literal["motion", "scripted"] = "motion"
    """Transition primitive before each skill: the OMPL motion planner (the paper's setting),
    or the 5-DoF waypoint approach (no collision checking; faster, for tests)."""


@dataclass(frozen=True)
class BaselinesConfig:
    """Hyper-parameters of all baselines (each section is read by one method only)."""

    flat: FlatConfig = field(default_factory=FlatConfig)
    crl: CRLConfig = field(default_factory=CRLConfig)
    hrl: HRLConfig = field(default_factory=HRLConfig)
    symb_mp: SymbMPConfig = field(default_factory=SymbMPConfig)


def baselines_config(cfg: Any, run_path: str | Path | None = None) -> BaselinesConfig:
    """The run's BaselinesConfig: cfg.baselines, else run_path/baselines.yaml, else defaults."""
    own = getattr(cfg, "baselines", None)
    if isinstance(own, BaselinesConfig):
        return own
    if run_path is not None:
        path = Path(run_path) / BASELINES_FILE
        if path.is_file():
            from league_ms.config import load_config

            return load_config(path, BaselinesConfig)
    return BaselinesConfig()
