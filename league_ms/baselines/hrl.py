"""Hierarchical RL baseline, MAPLE-style (paper Sec. IV-C; Nasiriany et al. 2022).

A high-level policy picks, at every decision, one of a fixed set of parameterised primitives:

* skill primitives: the task's scripted skill of a lifted operator with an object binding, one
  per ground operator (Pick(cube1, table), Place(cube2, cube1), ...). It runs until that
  operator's effects hold or H steps pass. Nothing checks its preconditions: calling
  Place(cube1, target) with an empty hand just spends time, as a MAPLE primitive with bad
  parameters does. (These are the same privileged controllers Symb+MP executes, so HRL's
  ceiling is Symb+MP's; MAPLE's own reach/grasp/push primitives are weaker.)
* atomic primitives: one of 8 fixed 5-DoF moves (+-x, +-y, +-z at `atomic_step`, open, close),
  held for `atomic_repeat` env steps (MAPLE's atomic action, discretised).

The high-level policy is a double DQN (league_ms.baselines.dqn) over the full-state observation
(league_ms.baselines.flat_env.FlatObservation), one transition per decision (semi-MDP):

    reward = the staged oracle-plan reward at the decision's end (FlatConfig.reward)
             + affordance_weight * affordance,
    affordance = share of the current oracle stage's objects among the primitive's arguments

The affordance is MAPLE's affordance score with the target objects taken from the oracle plan, as
the paper describes. Episodes end when the task is complete (goal + every plan stage,
league_ms.baselines.flat_env.task_complete) or after `steps_per_stage` env steps per plan
stage (as for the flat baselines). Budget: env steps. Evaluation: the greedy policy from true
initial states with the fixed seeds; metrics, rounds and checkpoints as the other baselines.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from tqdm import tqdm

from league_ms.baselines.common import (
    BaselineState,
    EpisodeLog,
    config_from_dict,
    eval_due,
    fresh_metrics,
    load_policy,
    load_state,
    log_eval,
    out_of_budget,
    round_record,
    save_policy,
    save_state,
)
from league_ms.baselines.config import BaselinesConfig, HRLConfig, baselines_config
from league_ms.baselines.dqn import DQN, DQNConfig
from league_ms.baselines.flat_env import FlatObservation, staged_reward, task_complete
from league_ms.envs import control
from league_ms.envs.base import LeagueTaskEnv
from league_ms.envs.skill_env import gripper_hold_action
from league_ms.league.config import LeagueConfig
from league_ms.league.evaluation import GoalEvaluation
from league_ms.league.runs import RunDir
from league_ms.league.skills import scripted_skills
from league_ms.learning.replay_buffer import ReplayBuffer

CHECKPOINT_KIND = "baseline-hrl"
TRAIN_SEED = 300_000_000
"""Training rounds reset with seeds TRAIN_SEED * (run seed + 1) + env steps so far."""

ATOMIC_MOVES: tuple[tuple[str, tuple[float, float, float, float, float]], ...] = (
    ("+x", (1.0, 0.0, 0.0, 0.0, math.nan)),
    ("-x", (-1.0, 0.0, 0.0, 0.0, math.nan)),
    ("+y", (0.0, 1.0, 0.0, 0.0, math.nan)),
    ("-y", (0.0, -1.0, 0.0, 0.0, math.nan)),
    ("+z", (0.0, 0.0, 1.0, 0.0, math.nan)),
    ("-z", (0.0, 0.0, -1.0, 0.0, math.nan)),
    ("open", (0.0, 0.0, 0.0, 0.0, control.GRIPPER_OPEN)),
    ("close", (0.0, 0.0, 0.0, 0.0, control.GRIPPER_CLOSED)),
)
"""Atomic moves: translation directions (scaled by HRLConfig.atomic_step) and gripper commands;
a nan gripper value keeps the gripper's current target."""


@dataclass(frozen=True)
class Primitive:
    label: str
    """`Pick(cube1, table)` or `atomic:+x`."""
    op_id: int
    """Ground operator (index into env.ground_operators) of a skill primitive; -1: atomic."""
    move: tuple[float, float, float, float, float] | None = None
    """The 5-DoF action of an atomic primitive."""


def primitive_set(env: LeagueTaskEnv, cfg: HRLConfig) -> list[Primitive]:
    """A skill primitive per ground operator, then the atomic moves."""
    out = [Primitive(str(op), i) for i, op in enumerate(env.ground_operators)]
    for name, move in ATOMIC_MOVES:
        scaled = tuple(v * cfg.atomic_step for v in move[:3]) + move[3:]
        out.append(Primitive(f"atomic:{name}", -1, scaled))  # type: ignore[arg-type]
    return out


Chooser = Callable[[torch.Tensor], torch.Tensor]
"""[k, obs_dim] observations of the envs that need a decision -> [k] primitive indices."""


class PrimitiveRunner:
    """Batched high-level episodes on a LeagueTaskEnv: decide, run primitives, emit transitions.

    Every env steps every control step; envs decide whenever their primitive ended, so envs
    running different primitives (of different durations) share one loop and one policy call.
    """

    def __init__(
        self, env: LeagueTaskEnv, cfg: HRLConfig, reward: str, steps_per_stage: int, horizon: int
    ) -> None:
        self.env, self.cfg, self.reward_kind = env, cfg, reward
        self.steps_per_stage, self.horizon = steps_per_stage, horizon
        self.observation = FlatObservation(env)
        self.obs_dim = self.observation.dim
        self.primitives = primitive_set(env, cfg)
        self.n_actions = len(self.primitives)
        self.skills = scripted_skills(env)
        self.names = [op.name for op in env.operators]
        dev, n_obj = env.device, len(env.objects)
        self.prim_op = torch.tensor([p.op_id for p in self.primitives], device=dev)
        self.prim_is_skill = self.prim_op >= 0
        moves = [p.move if p.move is not None else (0.0,) * 5 for p in self.primitives]
        self.prim_move = torch.tensor(moves, dtype=torch.float32, device=dev)
        op_objects = torch.zeros((len(env.ground_operators), n_obj), dtype=torch.bool)
        for i, op in enumerate(env.ground_operators):
            for o in op.objects:
                op_objects[i, env.object_index[o.name]] = True
        self.op_objects = op_objects.to(dev)
        prim_objects = torch.zeros((self.n_actions, n_obj), dtype=torch.bool, device=dev)
        prim_objects[self.prim_is_skill] = self.op_objects[self.prim_op[self.prim_is_skill]]
        self.prim_objects = prim_objects
        n = env.num_envs
        self.prim = torch.zeros(n, dtype=torch.long, device=dev)
        self.k = torch.zeros(n, dtype=torch.long, device=dev)
        self.ep_t = torch.zeros(n, dtype=torch.long, device=dev)
        self.limit = torch.ones(n, dtype=torch.long, device=dev)
        self.dec_obs = torch.zeros((n, self.obs_dim), device=dev)
        self.dec_aff = torch.zeros(n, device=dev)

    # ---------------------------------------------------------------------------------- parts

    def reset(self, seed: int | None) -> None:
        n = self.env.num_envs
        if seed is None:
            self.env.reset()
        else:
            self.env.reset(seed=[seed + k for k in range(n)] if n > 1 else seed)
        self._after_reset(torch.arange(n, device=self.env.device))

    def _after_reset(self, idx: torch.Tensor) -> None:
        env = self.env
        env.get_info()  # plans the oracle plan of the new initial states
        remaining = (env.plan_len - env.plan_stage).clamp(min=1)
        self.ep_t[idx] = 0
        self.limit[idx] = self.steps_per_stage * remaining[idx]

    def affordance(self, actions: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """[k] share of the current oracle stage's objects among the chosen primitives' args."""
        env = self.env
        stage = env.plan_stage[idx]
        cap = env.plan_ops.shape[1] - 1
        stage_op = env.plan_ops[idx, stage.clamp(max=cap)]
        target = self.op_objects[stage_op] & (stage < env.plan_len[idx])[:, None]
        hit = (target & self.prim_objects[actions]).sum(-1).float()
        return hit / target.sum(-1).clamp(min=1).float()

    def reward(self, info: dict[str, torch.Tensor]) -> torch.Tensor:
        if self.reward_kind == "normalized":
            return info["task_progress"].float()
        return staged_reward(info, self.env.plan_len).float()

    def _decide(self, choose: Chooser, need: torch.Tensor) -> None:
        env = self.env
        idx = need.nonzero()[:, 0]
        obs = self.observation()[idx]
        a = choose(obs).to(env.device).long()
        self.prim[idx] = a
        self.k[idx] = 0
        self.dec_obs[idx] = obs
        self.dec_aff[idx] = self.affordance(a, idx)
        is_skill = torch.zeros_like(need)
        is_skill[idx] = self.prim_is_skill[a]
        lifted = env.op_tables.lifted[self.prim_op[self.prim].clamp(min=0)]
        for li, name in enumerate(self.names):
            group = is_skill & (lifted == li)
            if bool(group.any()):
                self.skills[name].reset(env, group)

    def _action(self, alive: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        env = self.env
        n = env.num_envs
        op_ids = self.prim_op[self.prim].clamp(min=0)
        is_skill = self.prim_is_skill[self.prim] & alive
        hold = gripper_hold_action(env)
        move = self.prim_move[self.prim]
        grip = torch.where(torch.isnan(move[:, 4]), hold, move[:, 4])
        action = torch.cat([move[:, :4], grip[:, None]], -1)
        action = torch.where(alive[:, None], action, torch.zeros((n, 5), device=env.device))
        action[~alive, 4] = hold[~alive]
        lifted = env.op_tables.lifted[op_ids]
        for li, name in enumerate(self.names):
            group = is_skill & (lifted == li)
            if bool(group.any()):
                a = self.skills[name].act(env, op_ids, group).to(env.device)
                action = torch.where(group[:, None], a, action)
        return action, op_ids, is_skill

    # ---------------------------------------------------------------------------------- loops

    def run(
        self,
        choose: Chooser,
        max_steps: int | None = None,
        on_transition: Callable[..., None] | None = None,
        on_episode: Callable[[torch.Tensor, torch.Tensor], None] | None = None,
    ) -> int:
        """Training: step every env (resetting finished episodes) until `max_steps` env steps
        (summed over envs) were taken; returns them. Episodes running at the end are dropped.

        on_transition(obs, action, reward, next_obs, terminated) gets each finished decision;
        on_episode(progress, success) each finished episode.
        """
        env = self.env
        n = env.num_envs
        alive = torch.ones(n, dtype=torch.bool, device=env.device)
        need = alive.clone()
        steps = 0
        while max_steps is None or steps < max_steps:
            if bool(need.any()):
                self._decide(choose, need)
                need[:] = False
            action, op_ids, is_skill = self._action(alive)
            _, _, _, _, info = env.step(action)
            steps += n
            self.k += 1
            self.ep_t += 1
            success = info["success"].to(torch.bool).reshape(n)
            complete = task_complete(env, info)
            skill_end = is_skill & (
                env.effects_hold(op_ids, info["atoms"]) | (self.k >= self.horizon)
            )
            atomic_end = ~is_skill & (self.k >= self.cfg.atomic_repeat)
            truncated = (self.ep_t >= self.limit) & ~complete
            end = skill_end | atomic_end | complete | truncated
            if not bool(end.any()):
                continue
            idx = end.nonzero()[:, 0]
            if on_transition is not None:
                r = self.reward(info)[idx] + self.cfg.affordance_weight * self.dec_aff[idx]
                on_transition(
                    self.dec_obs[idx],
                    self.prim[idx],
                    r,
                    self.observation()[idx],
                    complete[idx],
                )
            ep_end = complete | truncated
            if bool(ep_end.any()):
                if on_episode is not None:
                    on_episode(info["task_progress"][ep_end].float(), success[ep_end])
                ended = ep_end.nonzero()[:, 0]
                env.reset(options={"env_idx": ended})
                self._after_reset(ended)
            need |= end
        return steps

    @torch.no_grad()
    def evaluate(self, choose: Chooser, goal: str, episodes: int, seed: int) -> GoalEvaluation:
        """Greedy episodes of `goal` with seeds seed, seed + 1, ... (as evaluate_goal)."""
        env = self.env
        previous = env.goal_name
        env.set_goal(goal)
        out = GoalEvaluation(goal, [], [])
        try:
            done = 0
            while done < episodes:
                n = env.num_envs
                self.reset(seed + done)
                progress = torch.zeros(n, device=env.device)
                success = torch.zeros(n, dtype=torch.bool, device=env.device)
                out.env_steps += self._run_eval(choose, progress, success)
                take = min(n, episodes - done)
                out.progress += progress[:take].cpu().tolist()
                out.success += success[:take].cpu().tolist()
                done += take
        finally:
            env.set_goal(previous)
        return out

    def _run_eval(self, choose: Chooser, progress: torch.Tensor, success: torch.Tensor) -> int:
        """One batch of evaluation episodes; fills progress/success [N] in place."""
        env = self.env
        n = env.num_envs
        alive = torch.ones(n, dtype=torch.bool, device=env.device)
        need = alive.clone()
        steps = 0
        while bool(alive.any()):
            if bool(need.any()):
                self._decide(choose, need & alive)
                need[:] = False
            action, op_ids, is_skill = self._action(alive)
            _, _, _, _, info = env.step(action)
            steps += int(alive.sum())
            self.k += alive.long()
            self.ep_t += alive.long()
            succ = info["success"].to(torch.bool).reshape(n)
            progress.copy_(torch.where(alive, info["task_progress"].float(), progress))
            success.copy_(torch.where(alive, succ, success))
            complete = task_complete(env, info)
            skill_end = is_skill & (
                env.effects_hold(op_ids, info["atoms"]) | (self.k >= self.horizon)
            )
            atomic_end = ~is_skill & (self.k >= self.cfg.atomic_repeat)
            over = self.ep_t >= self.limit
            alive &= ~(complete | over)
            need |= (skill_end | atomic_end) & alive
        return steps


# ------------------------------------------------------------------------------------------
# The run


def _dqn_config(cfg: LeagueConfig, hcfg: HRLConfig) -> DQNConfig:
    seed = cfg.sac.seed + cfg.seed * 1000
    return DQNConfig(hcfg.hidden, hcfg.gamma, hcfg.lr, hcfg.target_tau, seed)


def make_runner(cfg: LeagueConfig, bcfg: BaselinesConfig) -> PrimitiveRunner:
    from league_ms.league.curriculum import make_execution_env

    steps = bcfg.flat.steps_per_stage or cfg.execution.horizon
    env = make_execution_env(cfg)
    return PrimitiveRunner(env, bcfg.hrl, bcfg.flat.reward, steps, cfg.execution.horizon)


def epsilon(hcfg: HRLConfig, decisions: int) -> float:
    frac = min(decisions / hcfg.eps_decay_decisions, 1.0)
    return hcfg.eps_start + frac * (hcfg.eps_end - hcfg.eps_start)


def run_hrl(
    cfg: LeagueConfig, run: RunDir, resume: bool = False, progress: bool = True
) -> BaselineState:
    """`league-ms train TASK --method hrl`."""
    torch.manual_seed(cfg.seed)
    bcfg = baselines_config(cfg, run.path)
    hcfg = bcfg.hrl
    runner = make_runner(cfg, bcfg)
    dev = runner.env.device
    learner = DQN(runner.obs_dim, runner.n_actions, _dqn_config(cfg, hcfg), dev)
    buffer = ReplayBuffer(hcfg.buffer_size, runner.obs_dim, 1, dev, "hrl:decisions", cfg.seed)
    if resume:
        state, data = load_state(run, CHECKPOINT_KIND)
        learner.load_state_dict(data["learner"])
        buffer.load_state_dict(data["buffer"])
    else:
        fresh_metrics(run)
        state = BaselineState()
    cur = cfg.curriculum
    owed = 0.0
    bar = tqdm(
        total=cur.budget_steps,
        initial=min(state.env_steps, cur.budget_steps),
        desc=f"HRL {cfg.task}",
        unit="step",
        disable=not progress,
    )

    def train_choose(obs: torch.Tensor) -> torch.Tensor:
        k = obs.shape[0]
        if learner.decisions < hcfg.learning_starts:
            a = learner.random_actions(k)
        else:
            a = learner.act(obs, epsilon(hcfg, learner.decisions))
        learner.decisions += k
        return a

    def on_transition(obs, action, reward, next_obs, terminated) -> None:
        nonlocal owed
        buffer.add(obs, action.float()[:, None], reward, next_obs, terminated.float())
        if len(buffer) >= max(hcfg.learning_starts, hcfg.batch_size):
            owed += hcfg.updates_per_decision * obs.shape[0]
            while owed >= 1.0:
                learner.update(buffer.sample(hcfg.batch_size, dev))
                owed -= 1.0

    def greedy(obs: torch.Tensor) -> torch.Tensor:
        return learner.act(obs)

    try:
        while not out_of_budget(cfg, state):
            t0 = time.perf_counter()
            state.round += 1
            log = EpisodeLog()
            runner.reset(TRAIN_SEED * (cfg.seed + 1) + state.env_steps)
            steps = max(min(cur.train_steps, cur.budget_steps - state.env_steps), 1)
            used = runner.run(train_choose, steps, on_transition, log.add_untagged)
            state.env_steps += used
            state.episodes += len(log)
            state.wall_s += time.perf_counter() - t0
            record = round_record(
                state, log, ["high-level"], decisions=learner.decisions, updates=learner.num_updates
            )
            run.log(record)
            if eval_due(cfg, state):
                ev = runner.evaluate(greedy, cfg.goal, cfg.eval.episodes, cfg.eval.seed)
                log_eval(run, state, ev)
            labels = [p.label for p in runner.primitives]
            save_policy(run, "hrl", "dqn", learner, primitives=labels)
            payload = {"learner": learner.state_dict(), "buffer": buffer.state_dict()}
            save_state(run, CHECKPOINT_KIND, state, payload)
            bar.n = min(state.env_steps, cur.budget_steps)
            bar.set_postfix(round=state.round, progress=f"{record['progress_mean']:.2f}")
            bar.refresh()
    finally:
        bar.close()
        runner.env.close()
    return state


def evaluate_run(
    run: RunDir, cfg: LeagueConfig, goals: Sequence[str], episodes: int, seed: int
) -> list[GoalEvaluation]:
    """The run's saved high-level policy, greedy, on each goal."""
    bcfg = baselines_config(cfg, run.path)
    runner = make_runner(cfg, bcfg)
    try:
        data = load_policy(run, runner.env.device)
        labels = [p.label for p in runner.primitives]
        if list(data["primitives"]) != labels:
            from league_ms.baselines.evaluation import EvaluationError

            raise EvaluationError(
                f"{run.path}: policy was trained on primitives {list(data['primitives'])}, "
                f"this task has {labels}"
            )
        dcfg = config_from_dict(DQNConfig, data["config"])
        learner = DQN(runner.obs_dim, runner.n_actions, dcfg, runner.env.device)
        learner.load_state_dict(data["learner"])
        return [runner.evaluate(learner.act, g, episodes, seed) for g in goals]
    finally:
        runner.env.close()
