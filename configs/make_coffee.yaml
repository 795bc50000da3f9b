# LEAGUE on MakeCoffee (paper Sec. V-A): the project's defaults (league_ms/league/config.py,
# LeagueConfig), but for what is below; a table here merges into them key by key.
# Override any key from the CLI: --set curriculum.train_steps=2000
curriculum:
  converge_rounds: 3     # 3 rounds in a row of N/N: 12 clean executions, not 4, end a run
