# The largest sweep this 2-core CPU machine allows in a few hours: StackAtTarget, all six methods,
# 3 seeds, a 30k env-step budget per run (the paper trains for far longer; this shows the
# ordering of the methods early in training, not their final performance).
#   league-ms sweep configs/sweeps/stack_at_target_small.yaml --workers 2
#   league-ms report sweeps/stack_at_target_small --workers 2
# Measured on 2 shared cores (load ~5): one 3000-step round of sac/hrl/crl takes 45-70 s plus
# ~20 s per 5-episode evaluation, so ~10-15 min per learning run and ~2 h for the sweep with
# --workers 2, plus ~20 min for the report's per-goal evaluations.
name: stack_at_target_small
tasks: [StackAtTarget]
methods: [league, sac, crl, hrl, symb-mp, symb-rl]
seeds: [0, 1, 2]
overrides:
  - curriculum.budget_steps=30000
  - curriculum.train_steps=3000
  - curriculum.workers=1           # one skill-env worker per LEAGUE run: two runs share 2 cores
  - eval.episodes=5
  - eval.every_rounds=1            # LEAGUE rounds are long (executions + K steps per failing skill)
method_overrides:
  # the flat methods' rounds are K = 3000 steps: evaluate every other one (6000 steps)
  sac: "eval.every_rounds=2"
  crl: "eval.every_rounds=2"
  hrl: "eval.every_rounds=2"
  # Symb+MP learns nothing: one evaluation with as many episodes as Table I uses
  symb-mp: "eval.episodes=10"
baselines:
  crl: {ladder_episodes: 8}
  symb_mp: {approach: motion}
report:
  episodes: 10
workers: 2
