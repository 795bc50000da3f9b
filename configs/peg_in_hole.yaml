# LEAGUE on PegInHole: the project's defaults (league_ms/league/config.py, LeagueConfig) unchanged.
# Override any key from the CLI: --set curriculum.train_steps=2000
{}
