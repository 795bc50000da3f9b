"""What every `examples/<task>.py` does.

With no flags: load the shipped skills (skills/<task>/), run a few seeded episodes of the
training goal, print `task progress X`, write a per-episode progress plot and an mp4 of the
first episode. With `--train BUDGET`: learn the task from scratch with LEAGUE for BUDGET env
steps first (the task's shipped config, as `league-ms train <Task>` does) and show those skills.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from league_ms.config import dump_config
from league_ms.league.commands import DemoConfig, demo_main, load_league_config, resolve_task, snake

REPO = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class ExampleConfig:
    train: int | None = None
    """learn from scratch for this many env steps instead of loading the shipped skills"""
    episodes: int = 3
    """seeded episodes of the training goal to run"""
    seed: int = 77_000
    """first episode's seed (episodes use seed, seed + 1, ...; never used while training)"""
    video: bool = True
    """film the first episode (rendered on the CPU: the slow part)"""
    resolution: int = 256
    out: str = "runs/examples"


def run_example(task: str, cfg: ExampleConfig) -> int:
    """Shipped (or freshly trained) skills on the training goal; returns an exit code."""
    task_id = resolve_task(task)
    skills = str(REPO / "skills" / snake(task_id))
    out = Path(cfg.out) / snake(task_id)
    if cfg.train is not None:
        import torch

        from league_ms.league.curriculum import run_curriculum
        from league_ms.league.plots import plot_proficiency, plot_progress
        from league_ms.league.runs import RunDir

        torch.set_num_threads(1)
        league = load_league_config(
            task_id, None, runs_dir=cfg.out, **{"curriculum.budget_steps": cfg.train}
        )
        run = RunDir.create(league.runs_dir, task_id, "league", league.seed, dump_config(league))
        print(f"training {task_id} from scratch for {cfg.train} env steps -> {run.path}")
        run_curriculum(league, run)
        plot_progress(run.metrics(), run.plots_dir / "progress.png", task_id)
        plot_proficiency(run.metrics(), run.plots_dir / "proficiency.png", task_id)
        skills, out = str(run.path), run.path / "example"
    return demo_main(
        DemoConfig(
            skills=skills,
            task=task,
            episodes=cfg.episodes,
            seed=cfg.seed,
            out=str(out),
            video=cfg.video,
            resolution=cfg.resolution,
        )
    )
