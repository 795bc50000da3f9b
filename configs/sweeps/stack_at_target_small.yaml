# The largest sweep this 2-core CPU machine allows in a few hours: StackAtTarget, all six methods,
# 3 seeds, a 30k env-step budget per run (the paper trains for far longer; this shows the
# ordering of the methods early in training, not their final performance).
#   league-ms sweep configs/sweeps/stack_at_target_small.yaml --workers 2
#   league-ms report sweeps/stack_at_target_small --workers 2
# Measured cost per run on 2 shared cores: see the lead's report / docs/benchmarks.md.
name: stack_at_target_small
tasks: [StackAtTarget]
methods: [league, sac, crl, hrl, symb-mp, symb-rl]
seeds: [0, 1, 2]
overrides:
  - curriculum.budget_steps=30000
  - curriculum.train_steps=3000
  - curriculum.workers=1           # one process per run: the sweep runs two runs side by side
  - eval.episodes=5
  - eval.every_rounds=2
method_overrides:
  # Symb+MP learns nothing: one evaluation with as many episodes as Table I uses
  symb-mp: "eval.episodes=10"
baselines:
  crl: {ladder_episodes: 8}
  symb_mp: {approach: motion}
report:
  episodes: 10
workers: 2
