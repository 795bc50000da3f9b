"""Sweeps (tasks x methods x seeds on local processes or Ray) and the paper's report.

- config.py   SweepSpec (configs/sweeps/*.yaml), RunSpec, expand()
- rundirs.py  run directories, completion markers, the training worker
- worker.py   `python -m league_ms.sweep.worker train|evaluate RUN_DIR` (one job, one process)
- backends.py LocalBackend (process pool) and RayBackend (Ray tasks, any cluster)
- sweep.py    run_sweep(): prepare, skip finished, run the rest, transfer runs last
- report.py   build_report(): Fig. 4 / Table I / Fig. 7-style PNG + Markdown
- cli.py      `league-ms sweep` (SweepConfig/sweep_main),
              `league-ms report` (ReportConfig/report_main)
"""
