"""The whole LEAGUE loop (paper Alg. 1 and 2) in public API, read top to bottom.

    python examples/league_loop.py                    # StackAtTarget, a small budget (~15 min)
    python examples/league_loop.py --task PegInHole --budget 60000

`league-ms train` runs the same loop with checkpoints, metrics, evaluation and plots
(league_ms.league.curriculum); this file leaves those out so that the algorithm shows:

    PARSE:    x -> x_Psi            env.symbolic_state(i)  (the batched atom tensor of the step)
    SEARCH:   x_Psi, g -> plan      plan_task(env.task(i), env.operators)  (A* + h_max)
    Alg. 2:   run the plan          try_solve_task: per stage the transition primitive, then the
                                    skill until its effects hold or H steps; verify; record the
                                    start state of every skill that failed
    Alg. 1:   learn what failed     failure states -> the skill's start-state pool -> a SkillEnv
                                    (EXTRACT observation, R_psi reward) -> SAC for K steps
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
import tyro

from league_ms.envs import control
from league_ms.envs.extract import SkillObservation
from league_ms.envs.factory import make_task_env
from league_ms.envs.skill_env import SkillEnv, SkillEnvConfig
from league_ms.envs.start_pool import StartStatePool
from league_ms.league.evaluation import evaluate_goal
from league_ms.league.execution import ExecutionConfig, make_primitives, try_solve_task
from league_ms.league.skills import LearnedSkill
from league_ms.learning.replay_buffer import ReplayBuffer
from league_ms.learning.sac import SAC, SACConfig, train_sac
from league_ms.symbolic.search import plan_task


@dataclass(frozen=True)
class Args:
    task: str = "StackAtTarget-v0"
    """a registered LEAGUE task"""
    budget: int = 30_000
    """env steps of executions and training, summed"""
    episodes_per_round: int = 4
    """N: task executions per round (Alg. 1)"""
    train_steps: int = 3_000
    """K: SAC env steps per failing skill per round"""
    horizon: int = 60
    """H: skill steps per plan stage"""
    approach: str = "scripted"
    """transition primitive: scripted (5-DoF waypoints), motion (OMPL) or none"""
    seed: int = 0


def main(args: Args) -> None:
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    env = make_task_env(args.task)  # executions; SkillEnvs get their own env below
    execution = ExecutionConfig(horizon=args.horizon, approach=args.approach)
    primitives = make_primitives(execution, args.seed)

    # one SAC learner (and replay buffer) per lifted operator, shared by its ground instances
    sac_cfg = SACConfig(hidden=(256, 256), gamma=0.9, learning_starts=1000, updates_per_step=0.5)
    learners, buffers, pools = {}, {}, {}
    for op in env.operators:
        obs_dim = SkillObservation(env, op.name).dim
        bound = torch.tensor(SkillEnvConfig(op.name).action_bound)
        learners[op.name] = SAC(obs_dim, control.ACTION_DIM, sac_cfg, "cpu", -bound, bound)
        buffers[op.name] = ReplayBuffer(200_000, obs_dim, control.ACTION_DIM, "cpu", seed=args.seed)
        pools[op.name] = StartStatePool.for_env(env, op.name, max_size=2000)
    skills = {name: LearnedSkill(name, learner) for name, learner in learners.items()}

    # a first look at the symbolic side: PARSE and SEARCH in one env
    env.reset(seed=args.seed)
    print("x_Psi =", sorted(map(str, env.symbolic_state(0))))
    print("plan  =", [str(op) for op in plan_task(env.task(0), env.operators).plan])

    steps, episodes, rnd = 0, 0, 0
    while steps < args.budget:
        rnd += 1
        # Alg. 1 line 3: N task executions with the current skills (Alg. 2), failures -> D
        failures, progress = [], []
        for _ in range(args.episodes_per_round):
            env.reset(seed=args.seed * 1_000_000 + episodes)
            result = try_solve_task(env, skills, execution, primitives)
            failures += result.failures
            progress.append(float(result.progress[0]))
            steps += result.env_steps
            episodes += 1
        # Alg. 1 lines 4-6: train every skill that failed, from the states where it failed
        failed = sorted({f.operator for f in failures})
        for name in failed:
            for f in failures:
                if f.operator == name:
                    pools[name].add(f.state, [f.ground_op], approached=False, source=f"round{rnd}")
            cfg = SkillEnvConfig(name, horizon=args.horizon, approach=args.approach, verify="full")
            skill_env = SkillEnv(make_task_env(args.task), pools[name], cfg, seed=args.seed)
            before = learners[name].env_steps
            train_sac(
                skill_env,
                learners[name].cfg,
                total_steps=args.train_steps,
                buffer=buffers[name],
                agent=learners[name],
                progress=False,
            )
            steps += learners[name].env_steps - before
            skill_env.close()
        mean = sum(progress) / len(progress)
        print(f"round {rnd:3d}  env steps {steps:7d}  progress {mean:.2f}  trained {failed}")
        if not failed:  # every skill succeeded in every execution: converged
            break

    # evaluation on seeds never used above
    for goal in env.goal_names:
        ev = evaluate_goal(env, skills, goal, 8, 77_000, replace(execution))
        print(f"{goal}: task progress {ev.progress_mean:.3f} +- {ev.progress_std:.3f}")
    primitives.close()
    env.close()


if __name__ == "__main__":
    main(tyro.cli(Args))
