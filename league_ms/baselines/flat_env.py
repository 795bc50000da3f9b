"""The whole task as one flat RL environment, for the plan-free baselines (SAC, CRL, HRL).

LEAGUE's learners see one operator at a time (league_ms.envs.skill_env); the baselines of paper
Sec. IV-C see the whole task:

* observation = the full state: the robot state of the skills (league_ms.envs.skill_env
  ROBOT_SEGMENTS), every object's features x(o) in `env.objects` order, each followed by its
  position relative to the TCP, and the oracle plan's progress through its stages (stage / L).
  The last value keeps the staged reward Markov: the stage never goes back, so a state seen
  after a stage was reached (say, a cube parked off the target again) would otherwise carry two
  different rewards;
* reward = the staged reward of the oracle plan (`staged_reward`): completed stages plus the
  current stage's R_psi, in [0, L]; or that divided by L (task progress) with "normalized";
* action = the skills' 5-DoF action box (SkillEnvConfig.action_bound), so the comparison with
  LEAGUE is on the same controller at the same speed limits;
* an episode terminates when the goal holds and the plan's stages are complete
  (`task_complete`), and is truncated after `steps_per_stage` env steps per remaining plan
  stage (the skills' horizon H by default), so a flat policy gets the time budget LEAGUE's
  skills get for the same plan.

`FlatTaskEnv` satisfies the learners' batched-env protocol (league_ms.learning.vec_env) over one
LeagueTaskEnv of any num_envs: CPU (num_envs=1, in process) or GPU (one batched env). Resets go to
the env's initial-state distribution unless a `StartSampler` puts some envs into recorded states
(CRL's reverse curriculum). `evaluate_flat` scores a flat policy with the same fixed seeds and the
same task progress as league_ms.league.evaluation.evaluate_goal.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import torch

from league_ms.envs import control
from league_ms.envs.base import LeagueTaskEnv
from league_ms.envs.extract import REL_TCP, ROBOT_SEGMENTS, SkillObservation
from league_ms.envs.skill_env import SkillEnvConfig
from league_ms.league.evaluation import GoalEvaluation
from league_ms.learning.layout import ObservationLayout
from league_ms.learning.vec_env import StepResult


class FlatEnvError(RuntimeError):
    """A flat task env was set up or driven inconsistently (names what and where)."""


def staged_reward(info: dict[str, torch.Tensor], plan_len: torch.Tensor) -> torch.Tensor:
    """[N] staged oracle-plan reward: completed stages + R_psi of the current stage.

    `info` is a LeagueTaskEnv step/evaluate info; task progress is (stage + R_psi) / L with the
    current R_psi dropped once every stage is done, so this is exactly L at the goal's plan end
    and k + R_psi(stage k) in between (R_psi < 1 until the stage's effects hold).
    """
    return info["task_progress"] * plan_len.to(info["task_progress"].dtype)


def task_complete(env: LeagueTaskEnv, info: dict[str, torch.Tensor]) -> torch.Tensor:
    """bool [N]: the goal holds and every oracle-plan stage's effects were reached.

    The goal can hold a step before the plan's last effects do (the top cube rests on the
    bottom one while the gripper still closes on it: Place's HandEmpty is not there yet), so a
    flat episode ends only when both hold, where the staged reward is exactly L.
    """
    success = info["success"].to(torch.bool).reshape(env.num_envs)
    return success & (info["plan_stage"] >= env.plan_len)


class FlatObservation:
    """[N, dim] full-state observation of a task env (see the module docstring).

    The robot segments and the TCP-relative object positions are the skills' own
    (league_ms.envs.skill_env ROBOT_SEGMENTS, REL_TCP), so a flat policy is not handicapped
    against LEAGUE's skills by its input encoding, only by what it has to attend to.
    """

    def __init__(self, env: LeagueTaskEnv) -> None:
        self.env = env
        self._robot = SkillObservation(env, env.operators[0].name)
        segments = list(ROBOT_SEGMENTS)
        for o in env.objects:
            segments += [(f"{o.name}.x", env.feature_layout(o).dim), (f"{o.name}.{REL_TCP}", 3)]
        self.layout = ObservationLayout.of([*segments, ("plan.stage_fraction", 1)])
        self.dim = self.layout.dim

    def __call__(self) -> torch.Tensor:
        env = self.env
        feats = env.object_features()
        robot = self._robot.robot_state()
        stage = env.plan_stage.float() / env.plan_len.clamp(min=1).float()
        parts = [robot]
        for o in env.objects:
            x = feats[o.name]
            parts += [x, x[:, :3] - robot[:, :3]]
        parts.append(stage[:, None])
        return torch.cat(parts, -1)


@dataclass
class StartChoice:
    """Where a StartSampler puts freshly reset envs."""

    state: dict | None
    """[m, ...] state-dict rows (LeagueTaskEnv.get_state_dict) for the envs `use` selects, in
    order; None when every env keeps its fresh initial state."""
    use: torch.Tensor
    """bool [k]: which of the k reset envs go to a recorded state."""
    tag: torch.Tensor
    """long [k]: a label of each start, reported back with the episode (CRL: its rung; 0 = a
    true initial state)."""


class StartSampler(Protocol):
    def __call__(self, env: LeagueTaskEnv, idx: torch.Tensor) -> StartChoice:
        """Starts for envs `idx` ([k] long), which were just reset to initial states."""


def _plan_remaining(env: LeagueTaskEnv) -> torch.Tensor:
    return (env.plan_len - env.plan_stage).clamp(min=1)


class FlatTaskEnv:
    """The whole task as a `BatchedEnv` with the staged oracle-plan reward (module docstring).

    `info` of a step carries, besides `final_obs` and `success`: `progress` [N] (task progress
    at s_{t+1}, before any reset), `done` [N] and `start_tag` [N] (the StartChoice tag of the
    episode that just ran).
    """

    def __init__(
        self,
        env: LeagueTaskEnv,
        reward: str = "staged",
        steps_per_stage: int = 60,
        action_bound: tuple[float, ...] | None = None,
        sampler: StartSampler | None = None,
    ) -> None:
        env = env.unwrapped if hasattr(env, "unwrapped") else env
        if env.control_mode != control.FIVE_DOF_CONTROL_MODE:
            raise FlatEnvError(
                f"FlatTaskEnv acts with the 5-DoF action; env control_mode is {env.control_mode!r}"
            )
        if reward not in ("staged", "normalized"):
            raise FlatEnvError(f"reward must be 'staged' or 'normalized', got {reward!r}")
        if steps_per_stage < 1:
            raise FlatEnvError(f"steps_per_stage must be >= 1, got {steps_per_stage}")
        self.env = env
        self.reward_kind = reward
        self.steps_per_stage = steps_per_stage
        self.sampler = sampler
        self.observation = FlatObservation(env)
        self.layout = self.observation.layout
        self.num_envs = env.num_envs
        self.obs_dim = self.observation.dim
        self.act_dim = control.ACTION_DIM
        self.device = env.device
        bound = action_bound if action_bound is not None else SkillEnvConfig().action_bound
        self.action_high = torch.tensor(bound, dtype=torch.float32, device=self.device)
        self.action_low = -self.action_high
        n, dev = self.num_envs, self.device
        self.t = torch.zeros(n, dtype=torch.long, device=dev)
        """[N] env steps in the current episode."""
        self.limit = torch.ones(n, dtype=torch.long, device=dev)
        """[N] the current episode's time limit (steps_per_stage x stages left at its start)."""
        self.tag = torch.zeros(n, dtype=torch.long, device=dev)
        """[N] the StartChoice tag of the current episode."""

    # ------------------------------------------------------------------------------------ API

    def reset(self, seed: int | None = None) -> torch.Tensor:
        """Reset every env (seeded: env k gets seed + k); [N, obs_dim] observations."""
        n = self.num_envs
        if seed is not None:
            self.env.reset(seed=[seed + k for k in range(n)] if n > 1 else seed)
        else:
            self.env.reset()
        self._after_reset(torch.arange(n, device=self.device))
        return self.observation()

    def observe(self) -> torch.Tensor:
        return self.observation()

    def reward(self, info: dict[str, torch.Tensor]) -> torch.Tensor:
        if self.reward_kind == "normalized":
            return info["task_progress"]
        return staged_reward(info, self.env.plan_len)

    def step(self, action: torch.Tensor) -> StepResult:
        env = self.env
        a = torch.as_tensor(action, dtype=torch.float32, device=self.device)
        _, _, _, _, info = env.step(a.reshape(self.num_envs, self.act_dim))
        reward = self.reward(info).float()
        success = info["success"].to(torch.bool).reshape(self.num_envs)
        progress = info["task_progress"].float().clone()
        self.t += 1
        terminated = task_complete(env, info)
        truncated = (self.t >= self.limit) & ~terminated
        final_obs = self.observation()
        obs = final_obs
        done = terminated | truncated
        tag = self.tag.clone()
        if bool(done.any()):
            self._reset_envs(done.nonzero()[:, 0])
            obs = self.observation()
        return StepResult(
            obs,
            reward,
            terminated,
            truncated,
            {
                "final_obs": final_obs,
                "success": success,
                "progress": progress,
                "done": done,
                "start_tag": tag,
            },
        )

    def close(self) -> None:
        self.env.close()

    # --------------------------------------------------------------------------------- resets

    def _reset_envs(self, idx: torch.Tensor) -> None:
        """Fresh initial states for envs idx (unseeded: their seeds follow from the last seeded
        reset, so a run is reproducible), then the sampler's recorded states where it says."""
        self.env.reset(options={"env_idx": idx})
        self._after_reset(idx)

    def _after_reset(self, idx: torch.Tensor) -> None:
        env = self.env
        # The first evaluate() after a reset plans the oracle plan of the new initial state; it
        # must run before a recorded state (with its own plan and stage) is put in.
        env.get_info()
        if self.sampler is not None:
            choice = self.sampler(env, idx)
            if choice.state is not None and bool(choice.use.any()):
                env.set_state_dict(choice.state, idx[choice.use])
            self.tag[idx] = choice.tag.to(self.device)
        else:
            self.tag[idx] = 0
        self.t[idx] = 0
        self.limit[idx] = self.steps_per_stage * _plan_remaining(env)[idx]


# ------------------------------------------------------------------------------------------
# Evaluation


Policy = Callable[[torch.Tensor], torch.Tensor]
"""[N, obs_dim] observations -> [N, act_dim] env-scale actions (deterministic for evaluation)."""


@torch.no_grad()
def evaluate_flat(
    flat: FlatTaskEnv, policy: Policy, goal: str, episodes: int, seed: int
) -> GoalEvaluation:
    """`episodes` episodes of `goal` from true initial states with seeds seed, seed + 1, ...

    The same seeds and the same score (task progress along the env's oracle plan at the end of
    the episode) as league_ms.league.evaluation.evaluate_goal. Envs whose episode ended hold
    still while the batch finishes. Leaves the env's goal as it was; the caller resets after.
    """
    env = flat.env
    previous = env.goal_name
    env.set_goal(goal)
    sampler, flat.sampler = flat.sampler, None
    out = GoalEvaluation(goal, [], [])
    try:
        done_eps = 0
        while done_eps < episodes:
            n = flat.num_envs
            obs = flat.reset(seed + done_eps)
            running = torch.ones(n, dtype=torch.bool, device=flat.device)
            progress = torch.zeros(n, device=flat.device)
            success = torch.zeros(n, dtype=torch.bool, device=flat.device)
            t = torch.zeros(n, dtype=torch.long, device=flat.device)
            limit = flat.limit.clone()
            steps0 = env.elapsed_steps.clone()
            while bool(running.any()):
                act = policy(obs).to(flat.device)
                hold = _hold_action(env)
                act = torch.where(running[:, None], act, hold)
                _, _, _, _, info = env.step(act)
                t += running.long()
                prog = info["task_progress"].float()
                succ = info["success"].to(torch.bool).reshape(n)
                progress = torch.where(running, prog, progress)
                success = torch.where(running, succ, success)
                running &= ~task_complete(env, info) & (t < limit)
                obs = flat.observation()
            take = min(n, episodes - done_eps)
            out.progress += progress[:take].cpu().tolist()
            out.success += success[:take].cpu().tolist()
            out.env_steps += int((env.elapsed_steps - steps0)[:take].sum())
            done_eps += take
    finally:
        flat.sampler = sampler
        env.set_goal(previous)
    return out


def _hold_action(env: LeagueTaskEnv) -> torch.Tensor:
    from league_ms.envs.skill_env import gripper_hold_action

    hold = torch.zeros((env.num_envs, control.ACTION_DIM), device=env.device)
    hold[:, 4] = gripper_hold_action(env)
    return hold


def flat_env_from_config(cfg: Any, bcfg: Any, sampler: StartSampler | None = None) -> FlatTaskEnv:
    """The FlatTaskEnv of a run: task, backend, num_envs and goal from its LeagueConfig."""
    from league_ms.league.curriculum import make_execution_env

    steps = bcfg.flat.steps_per_stage or cfg.execution.horizon
    return FlatTaskEnv(make_execution_env(cfg), bcfg.flat.reward, steps, sampler=sampler)
