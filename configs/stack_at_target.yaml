# LEAGUE on StackAtTarget (paper Sec. V-A).
# Only what differs from the defaults in league_ms/league/config.py (LeagueConfig); a table here
# merges into them key by key. Override any key from the CLI: --set curriculum.train_steps=2000
execution:
  horizon: 60            # H: Pick and Place end within 60 policy steps
curriculum:
  max_rounds: 100
  budget_steps: 200000   # converged after 56.5k env steps from scratch (docs/benchmarks.md)
  converge_rounds: 3     # 3 rounds in a row of N/N: 12 clean executions, not 4, end a run
