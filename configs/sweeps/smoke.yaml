# Smoke sweep: every method once on StackAtTarget at a toy budget (a few minutes on 2 cores).
# It shows the pipeline end to end (runs, resume, report), not learning:
#   league-ms sweep configs/sweeps/smoke.yaml && league-ms report sweeps/smoke
name: smoke
tasks: [StackAtTarget]
methods: [league, sac, crl, hrl, symb-mp, symb-rl]
seeds: [0]
overrides:
  - curriculum.budget_steps=300
  - curriculum.train_steps=150
  - curriculum.episodes_per_round=1
  - curriculum.workers=1
  - curriculum.asynchronous=false
  - execution.horizon=10
  - sac.hidden=[32,32]
  - sac.learning_starts=50
  - sac.batch_size=32
  - eval.episodes=2
  - eval.every_rounds=1
baselines:
  crl: {ladder_episodes: 1, window: 2}
  hrl: {hidden: [32, 32], learning_starts: 8, batch_size: 8}
  symb_mp: {approach: scripted}
report:
  episodes: 2
workers: 2
