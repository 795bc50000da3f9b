"""Typed configuration of a LEAGUE run (`configs/<task>.yaml`, overridable from the CLI).

The defaults here are the ones the project's tasks use; `configs/<task>.yaml` lists only what
differs for its task (a table there merges into these defaults key by key, a list replaces).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from league_ms.league.execution import ExecutionConfig
from league_ms.learning.sac import SACConfig


@dataclass(frozen=True)
class CurriculumConfig:
    """SKILLCURRICULUM (paper Alg. 1) hyper-parameters and the run's budget."""

    episodes_per_round: int = 4
    """N: task executions per round; a skill that fails in any of them is trained (strict)."""
    train_steps: int = 4000
    """K: env steps of RL training per failing skill per round (summed over workers)."""
    max_rounds: int = 200
    """Stop after this many rounds even if not converged."""
    budget_steps: int = 400_000
    """Stop once executions + training have used this many env steps."""
    converge_rounds: int = 1
    """Converged = this many rounds in a row in which every skill succeeded in all N runs."""
    pool_size: int = 2000
    """Start states kept per skill (its failure states, oldest dropped first)."""
    pool_sampling: Literal["uniform", "balanced"] = "uniform"
    """How training resets draw failure states: every state alike, or every ground operator
    alike (league_ms.envs.skill_env.SkillEnvConfig.sampling)."""
    workers: int = 2
    """CPU: SkillEnv worker processes per training call (GPU: ignored, one batched env)."""
    asynchronous: bool = True
    """CPU workers in subprocesses (False: in this process, for tests and debugging)."""
    reward_mode: Literal["absorbing", "psi"] = "absorbing"
    """How R_psi feeds the learner (league_ms.envs.skill_env.RewardMode)."""
    scripted: tuple[str, ...] = ()
    """Operators executed by the task's scripted skills and never trained (tests, ablations)."""
    frozen: tuple[str, ...] = ()
    """Operators whose skills, loaded from `init_skills`, are executed but never trained (their
    failures are still counted): an ablation, or to keep a library bit for bit."""
    full_state: bool = False
    """Skills observe every object instead of EXTRACT(x, op) (the Symb+RL ablation)."""
    reuse_skill_envs: Literal["auto", "always", "never"] = "auto"
    """Keep each operator's training env across rounds (swapping its start-state pool) instead
    of building one per round. "auto": on the GPU (one SkillEnv per operator), not on the CPU,
    where each kept env holds `workers` processes of ~0.7 GB."""
    rehearse_loaded: bool = True
    """Skills loaded from `init_skills` also pool the start states where they *succeeded*, so
    when one fails and is trained, its (empty) replay buffer fills from its usual starts as well
    as the failure, not from that one failure alone (docs/benchmarks.md)."""
    anchor_loaded: float = 1.0
    """Skills loaded from `init_skills` train with their policy held near the loaded one: this
    weight times the squared distance of the two policies' mean actions, added to the actor
    loss (`SAC.anchor_to_current`; 0: off). Without it a loaded Pick retrained on MakeCoffee's
    pods fell from 0.66 to 0.00 in one round; with 1.0 it stayed at 0.66-0.78 for three
    (`league-ms bench retrain-loaded`, docs/benchmarks.md "Transfer without collapse")."""
    anchor_decay: float = 1.0
    """After each round that trains an anchored skill, its anchor weight is multiplied by this
    (1: the anchor holds for the whole run; 0.5: halved every training round, so the skill is
    protected while its buffer is new and then free to leave the loaded policy)."""

    def __post_init__(self) -> None:
        for name in (
            "episodes_per_round",
            "train_steps",
            "max_rounds",
            "budget_steps",
            "converge_rounds",
            "pool_size",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not math.isfinite(self.anchor_loaded) or self.anchor_loaded < 0:
            raise ValueError(f"anchor_loaded must be finite and >= 0, got {self.anchor_loaded}")
        if not 0.0 < self.anchor_decay <= 1.0:
            raise ValueError(f"anchor_decay must be in (0, 1], got {self.anchor_decay}")
        if self.pool_sampling not in ("uniform", "balanced"):
            raise ValueError(
                f"pool_sampling must be 'uniform' or 'balanced', got {self.pool_sampling!r}"
            )
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")
        if self.reuse_skill_envs not in ("auto", "always", "never"):
            raise ValueError(
                f"reuse_skill_envs must be auto, always or never, got {self.reuse_skill_envs!r}"
            )
        both = sorted(set(self.frozen) & set(self.scripted))
        if both:
            raise ValueError(f"frozen and scripted both list {both}: a skill is one or the other")


@dataclass(frozen=True)
class EvalConfig:
    """Evaluation without learning: fixed seeds, per goal."""

    episodes: int = 8
    """E: episodes per goal."""
    seed: int = 10_000
    """Episode e of an evaluation resets with seed `seed + e` (the same in every round)."""
    every_rounds: int = 2
    """During training: evaluate on the training goal every this many rounds (0: never)."""
    goals: tuple[str, ...] = ()
    """Goals of `league-ms eval` (empty: every goal of the task)."""

    def __post_init__(self) -> None:
        # checked at load: `episodes: 0` used to divide by zero after a whole round of work
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        if self.every_rounds < 0:
            raise ValueError(f"every_rounds must be >= 0 (0: never), got {self.every_rounds}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0 (episode seeds are seed + e), got {self.seed}")
        empty = [i for i, g in enumerate(self.goals) if not str(g).strip()]
        if empty:
            raise ValueError(f"goals[{empty[0]}] is empty")


SKILL_SAC = SACConfig(
    hidden=(256, 256),
    gamma=0.9,  # a skill's reward arrives within its horizon of 60-80 steps
    buffer_size=200_000,
    learning_starts=1000,
    updates_per_step=0.5,
)
"""SAC of every learned skill (the generic `SACConfig()` defaults suit long flat tasks)."""


@dataclass(frozen=True)
class LeagueConfig:
    """A LEAGUE run: task, seed, execution (Alg. 2), curriculum (Alg. 1), learner, evaluation."""

    task: str = "StackAtTarget-v0"
    """Registered task env id."""
    goal: str = "train"
    """Training goal (a problem file of the task)."""
    seed: int = 0
    method: str = "league"
    sim_backend: Literal["cpu", "gpu"] = "cpu"
    num_envs: int = 1
    """Task envs per execution batch (> 1 needs the GPU backend)."""
    execution: ExecutionConfig = field(default_factory=ExecutionConfig)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    sac: SACConfig = field(default_factory=lambda: SKILL_SAC)
    eval: EvalConfig = field(default_factory=EvalConfig)
    init_skills: str | None = None
    """A skill library to start from (e.g. StowHammer skills for MakeCoffee, paper Fig. 7)."""
    runs_dir: str = "runs"

    def __post_init__(self) -> None:
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0 (episode seeds derive from it), got {self.seed}")
        if self.num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {self.num_envs}")
        if self.sim_backend == "cpu" and self.num_envs != 1:
            raise ValueError("the CPU backend runs num_envs=1 (use workers for CPU parallelism)")
