"""Perceive tagged objects, sync them into the simulator, and see how well the two agree.

    python examples/real_pose_sync.py                       # a simulated camera (default)
    python examples/real_pose_sync.py --source images:DIR   # recorded frames
    python examples/real_pose_sync.py --source realsense    # a RealSense colour stream

The camera source sees the "real" scene; the AprilTag pipeline (league_ms.perception) turns a
few frames into object poses; `league_ms.real.sync` writes them into a planning simulator,
which settles them and parses the symbolic state. Printed per object: how far the simulator
moved the estimate while settling, and, with the simulated camera, the error against the true
pose. Written: a side-by-side image (camera view | synced simulator, same camera) and the
parsed atoms.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import tyro

from league_ms.real.cli import RealConfig, RealSession


@dataclass(frozen=True)
class PoseSyncConfig:
    task: str = "StackThreeAtTarget"
    """task whose objects are tagged (its perception config: configs/real/<task>.yaml)"""
    source: str = "sim"
    """sim | images:DIR | realsense"""
    config: str | None = None
    """perception YAML (default: configs/real/<task>.yaml)"""
    seed: int = 0
    """seed of the simulated real scene (--source sim)"""
    frames: int | None = None
    """frames fused into one estimate (default: the config's filter window)"""
    out: str = "runs/examples/real_pose_sync"


def _truth_error(session: RealSession, name: str, settled: np.ndarray) -> tuple[float, float]:
    """(mm, deg) between a synced pose and the simulated real scene's true pose of `name`."""
    from league_ms.motion.ik import pose_error
    from league_ms.motion.primitive import entity_pose

    truth = entity_pose(session.robot.env, name, 0)
    dp, da = pose_error(settled, truth)
    return 1000.0 * dp, da


def main(cfg: PoseSyncConfig) -> int:
    from league_ms.perception.errors import PerceptionError
    from league_ms.real.errors import RealError
    from league_ms.real.sim_camera import SimTagSource
    from league_ms.real.sync import sync

    real = RealConfig(
        cfg.task, config=cfg.config, source=cfg.source, dry_run=True, seed=cfg.seed, out=cfg.out
    )
    try:
        session = RealSession(real)
    except (PerceptionError, RealError, ValueError) as e:
        print(f"real_pose_sync: error: {e}", file=sys.stderr)
        return 2
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        n = cfg.frames or session.perception.filter.window
        frames = [session.source.read().image for _ in range(n)]
        estimate = session.perceiver.perceive(frames)
        report = sync(session.env, estimate, session.bindings, session.robot.state())
        simulated = cfg.source == "sim"
        print(f"{session.task_id}: {len(estimate.objects)} object(s) from {n} frame(s)")
        header = f"{'object':<10} {'settle mm':>9} {'settle deg':>10}"
        print(header + (f" {'truth mm':>9} {'truth deg':>9}" if simulated else ""))
        for name, res in sorted(report.objects.items()):
            line = f"{name:<10} {1000 * res.translation:9.2f} {res.rotation_deg:10.2f}"
            if simulated:
                mm, deg = _truth_error(session, name, res.settled)
                line += f" {mm:9.2f} {deg:9.2f}"
            print(line)
        for text in report.exceeded:
            print(f"  beyond the sync limits: {text}")
        print("parsed: " + ", ".join(sorted(map(str, report.atoms))))
        synced = SimTagSource(session.env, session.perception, session.bindings).render()
        camera = frames[-1]
        if camera.shape != synced.shape:
            synced = cv2.resize(synced, (camera.shape[1], camera.shape[0]))
        side = np.hstack([camera, synced])
        path = out / "camera_vs_synced.png"
        cv2.imwrite(str(path), cv2.cvtColor(side, cv2.COLOR_RGB2BGR) if side.ndim == 3 else side)
        (out / "atoms.txt").write_text("\n".join(sorted(map(str, report.atoms))) + "\n")
        print(f"image: {path}")
    except (PerceptionError, RealError) as e:
        print(f"real_pose_sync: error: {e}", file=sys.stderr)
        return 2
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(PoseSyncConfig)))
