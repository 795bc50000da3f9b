# LEAGUE on StowObject (real-robot variant of StowHammer).
# Only what differs from the defaults in league_ms/league/config.py (LeagueConfig); a table here
# merges into them key by key. Override any key from the CLI: --set curriculum.train_steps=2000
execution:
  approach: scripted     # real loop: OMPL handovers failed its 7.5 rad/s^2 acceleration check
