"""Curriculum RL baseline (paper Sec. IV-C; VaPRL / JSRL style reverse curriculum).

    ladder = the states at the start of every stage of scripted oracle-plan executions,
             grouped by how many plan stages are left (rung r = r stages to go)
    rung = 1                                   # near success: one stage to go
    flat SAC (league_ms.baselines.sac) where every reset starts from a rung-r state
        (with `replay_prob`: from an easier rung), and
        once `threshold` of the last `window` episodes from rung r reached the goal: r += 1
    past the last rung every episode starts from the env's true initial states

Same staged reward, budget, evaluation (always from true initial states) and metrics as the SAC
baseline; the round records add the current `rung` (0 once the curriculum has run out). The
ladder's scripted executions are simulator steps and count towards the budget.
"""

from __future__ import annotations

from typing import Any

import torch
from tqdm import tqdm

from league_ms.baselines.common import BaselineState
from league_ms.baselines.config import CRLConfig, baselines_config
from league_ms.baselines.flat_env import FlatTaskEnv, StartChoice
from league_ms.baselines.sac import run_flat_sac
from league_ms.envs.base import LeagueTaskEnv
from league_ms.envs.plan_runner import PlanRunner
from league_ms.league.config import LeagueConfig
from league_ms.league.runs import RunDir
from league_ms.league.skills import scripted_skills

LADDER_SEED = 500_000_000
"""Ladder episodes reset with seeds LADDER_SEED + 10_000 * run seed + e: apart from the
training (league_ms.baselines.sac.TRAIN_SEED) and evaluation (eval.seed) episodes."""


class LadderError(RuntimeError):
    """The start-state ladder could not be recorded or does not fit the env."""


def _tree_cat(trees: list[Any]) -> Any:
    if isinstance(trees[0], dict):
        return {k: _tree_cat([t[k] for t in trees]) for k in trees[0]}
    return torch.cat(trees, 0)


def _tree_rows(tree: Any, idx: torch.Tensor, device: Any) -> Any:
    if isinstance(tree, dict):
        return {k: _tree_rows(v, idx, device) for k, v in tree.items()}
    return tree[idx].to(device)


class StartLadder:
    """Recorded stage-start states, each tagged with the number of plan stages left."""

    def __init__(self, states: dict, remaining: torch.Tensor) -> None:
        self.states = states
        """[P, ...] LeagueTaskEnv state-dict rows (CPU)."""
        self.remaining = remaining.long().cpu()
        """[P] plan stages left from each row (1 = the last stage)."""

    def __len__(self) -> int:
        return len(self.remaining)

    @property
    def rungs(self) -> int:
        return int(self.remaining.max()) if len(self) else 0

    def rows(self, idx: torch.Tensor, device: Any) -> dict:
        return _tree_rows(self.states, idx.cpu(), device)

    def state_dict(self) -> dict[str, Any]:
        return {"states": self.states, "remaining": self.remaining}

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> StartLadder:
        return cls(state["states"], state["remaining"])


@torch.no_grad()
def record_ladder(
    env: LeagueTaskEnv, episodes: int, seed: int, horizon: int, progress: bool = False
) -> tuple[StartLadder, int]:
    """(ladder, env steps): scripted executions of each env's oracle plan, batched over envs,
    recording the state at the start of every stage. An env whose scripted skill does not reach
    its effects within `horizon` steps stops recording (its earlier rows are kept)."""
    skills = scripted_skills(env)
    n = env.num_envs
    rows: list[dict] = []
    remaining: list[torch.Tensor] = []

    def record(idx: torch.Tensor, ops: list) -> None:
        rows.append(env.get_state_dict(idx))
        remaining.append(
            torch.tensor([len(runner.plans[i]) - runner.cursor[i] for i in idx.tolist()])
        )

    runner = PlanRunner(env, skills, None, horizon, record)
    bar = tqdm(total=episodes, desc="CRL ladder", unit="episode", disable=not progress)
    done_eps = 0
    while done_eps < episodes:
        env.reset(seed=[seed + done_eps + k for k in range(n)] if n > 1 else seed + done_eps)
        env.get_info()
        runner.load([env.oracle_plan(i) for i in range(n)])
        runner.run()
        done_eps += n
        bar.update(n)
    steps = int(runner.policy_steps.sum())
    bar.close()
    if not rows:
        raise LadderError(f"{type(env).__name__}: no stage-start state recorded in {episodes} eps")
    return StartLadder(_tree_cat(rows), torch.cat(remaining)), steps


class ReverseCurriculum:
    """The rung schedule and the start sampler of CRL (module docstring)."""

    def __init__(self, config: CRLConfig, seed: int = 0) -> None:
        self.cfg = config
        self.seed = seed
        self.ladder: StartLadder | None = None
        self.rung = 1
        """Current rung (stages to go); ladder.rungs + 1 means true initial states only."""
        self.window: list[bool] = []
        self.generator = torch.Generator()
        self.generator.manual_seed(seed)

    # -- StartCurriculum protocol (league_ms.baselines.sac)

    def setup(self, flat: FlatTaskEnv, progress: bool) -> int:
        self.ladder, steps = record_ladder(
            flat.env,
            self.cfg.ladder_episodes,
            LADDER_SEED + 10_000 * self.seed,
            self.cfg.collect_horizon,
            progress,
        )
        return steps

    @property
    def finished(self) -> bool:
        return self.ladder is None or self.rung > self.ladder.rungs

    def sampler(self, env: LeagueTaskEnv, idx: torch.Tensor) -> StartChoice:
        k = len(idx)
        tag = torch.zeros(k, dtype=torch.long)
        use = torch.zeros(k, dtype=torch.bool)
        if self.finished:
            return StartChoice(None, use.to(env.device), tag)
        assert self.ladder is not None
        rung = torch.full((k,), self.rung, dtype=torch.long)
        if self.rung > 1:
            easier = torch.rand(k, generator=self.generator) < self.cfg.replay_prob
            lower = torch.randint(1, self.rung, (k,), generator=self.generator)
            rung = torch.where(easier, lower, rung)
        picks = []
        for j in range(k):
            candidates = (self.ladder.remaining == rung[j]).nonzero()[:, 0]
            if len(candidates) == 0:
                continue  # no recorded plan is that long: a true initial state
            use[j] = True
            tag[j] = rung[j]
            picks.append(candidates[torch.randint(len(candidates), (1,), generator=self.generator)])
        state = self.ladder.rows(torch.cat(picks), env.device) if picks else None
        return StartChoice(state, use.to(env.device), tag)

    def on_done(self, tags: torch.Tensor, success: torch.Tensor) -> None:
        if self.finished:
            return
        for tag, ok in zip(tags.cpu().tolist(), success.cpu().tolist(), strict=True):
            if tag == self.rung:
                self.window.append(bool(ok))
        self.window = self.window[-self.cfg.window :]
        full = len(self.window) >= self.cfg.window
        if full and sum(self.window) / len(self.window) >= self.cfg.threshold:
            self.rung += 1
            self.window = []

    def record(self) -> dict[str, Any]:
        return {"rung": 0 if self.finished else self.rung}

    def state_dict(self) -> dict[str, Any]:
        return {
            "ladder": self.ladder.state_dict() if self.ladder is not None else {},
            "rung": self.rung,
            "window": list(self.window),
            "generator": self.generator.get_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.ladder = StartLadder.from_state_dict(state["ladder"]) if state["ladder"] else None
        self.rung = int(state["rung"])
        self.window = [bool(x) for x in state["window"]]
        self.generator.set_state(state["generator"])


def run_crl(
    cfg: LeagueConfig, run: RunDir, resume: bool = False, progress: bool = True
) -> BaselineState:
    """`league-ms train TASK --method crl`."""
    bcfg = baselines_config(cfg, run.path)
    curriculum = ReverseCurriculum(bcfg.crl, seed=cfg.seed)
    return run_flat_sac(cfg, run, resume, progress, method="crl", curriculum=curriculum)
