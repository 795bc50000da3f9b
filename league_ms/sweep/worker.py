"""The process that does one job of a sweep or report on one run directory.

    python -m league_ms.sweep.worker train RUN_DIR
    python -m league_ms.sweep.worker evaluate RUN_DIR --episodes 10 --seed 20000 [--goals G ...]

Both backends start this (the Ray backend inside a Ray task), so a run behaves the same
wherever it runs, a crash in the simulator takes only its own process down, and the output lands
in RUN_DIR/log.txt. Exit code 0 on success, 1 when the job raised (the traceback is in the log).
"""

from __future__ import annotations

import argparse
import sys
import traceback


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m league_ms.sweep.worker")
    sub = parser.add_subparsers(dest="job", required=True)
    train = sub.add_parser("train", help="train or resume a run to its end")
    train.add_argument("run_dir")
    ev = sub.add_parser("evaluate", help="evaluate a finished run on its task's goals")
    ev.add_argument("run_dir")
    ev.add_argument("--episodes", type=int, required=True)
    ev.add_argument("--seed", type=int, required=True)
    ev.add_argument("--goals", nargs="*", default=None)
    args = parser.parse_args(argv)
    try:
        if args.job == "train":
            from league_ms.sweep.rundirs import train_run

            done = train_run(args.run_dir)
            print(f"finished {args.run_dir}: {done}", flush=True)
        else:
            from league_ms.sweep.report import evaluate_goals

            rows = evaluate_goals(args.run_dir, args.episodes, args.seed, args.goals)
            print(f"evaluated {args.run_dir}: {rows}", flush=True)
    except Exception:
        traceback.print_exc()
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
