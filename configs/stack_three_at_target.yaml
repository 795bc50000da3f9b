# LEAGUE on StackThreeAtTarget (real-robot variant of StackAtTarget, three cubes).
# Only what differs from the defaults in league_ms/league/config.py (LeagueConfig); a table here
# merges into them key by key. Override any key from the CLI: --set curriculum.train_steps=2000
execution:
  horizon: 60
  approach: scripted     # real loop: OMPL handovers failed its 7.5 rad/s^2 acceleration check
curriculum:
  max_rounds: 100
  budget_steps: 200000
