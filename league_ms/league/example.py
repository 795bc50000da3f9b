"""What every `examples/<task>.py` does: train LEAGUE briefly, evaluate every goal, film one run."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from league_ms.config import dump_config
from league_ms.league.commands import load_league_config, resolve_task, snake


@dataclass(frozen=True)
class ExampleConfig:
    budget: int = 20_000
    """env steps of LEAGUE training (executions + skill training)"""
    seed: int = 0
    episodes: int = 4
    """evaluation episodes per goal"""
    video: bool = True
    out: str = "runs/examples"


def run_example(task: str, cfg: ExampleConfig) -> Path:
    """Train -> evaluate each goal -> video of the training goal; returns the run directory."""
    import torch

    from league_ms.envs.skill_env import make_task_env
    from league_ms.league.commands import load_skills
    from league_ms.league.curriculum import run_curriculum
    from league_ms.league.evaluation import evaluate_goal
    from league_ms.league.plots import plot_proficiency, plot_progress
    from league_ms.league.runs import RunDir
    from league_ms.league.video import record_frames, write_video

    torch.set_num_threads(1)
    task_id = resolve_task(task)
    league = load_league_config(
        task_id, None, seed=cfg.seed, runs_dir=cfg.out, **{"curriculum.budget_steps": cfg.budget}
    )
    run = RunDir.create(league.runs_dir, task_id, league.method, league.seed, dump_config(league))
    print(f"training {task_id} for {cfg.budget} env steps -> {run.path}")
    run_curriculum(league, run)
    plot_progress(run.metrics(), run.plots_dir / "progress.png", task_id)
    plot_proficiency(run.metrics(), run.plots_dir / "proficiency.png", task_id)

    render = {"render_mode": "rgb_array", "render_backend": "cpu"} if cfg.video else {}
    env = make_task_env(task_id, **render)
    skills = load_skills(env, str(run.path), fallback_scripted=True)
    for goal in env.goal_names:
        ev = evaluate_goal(env, skills, goal, cfg.episodes, league.eval.seed, league.execution)
        print(
            f"  {goal}: progress {ev.progress_mean:.2f} +- {ev.progress_std:.2f}, "
            f"success {ev.success_rate:.2f}"
        )
    if cfg.video:
        frames: list = []
        env.reset(seed=league.eval.seed)
        with record_frames(env, frames):
            evaluate_goal(env, skills, league.goal, 1, league.eval.seed, league.execution)
        print(f"video: {write_video(frames, run.videos_dir / f'{snake(task_id)}.mp4')}")
    env.close()
    return run.path
