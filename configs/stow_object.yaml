# LEAGUE on StowObject (the real-robot variant of StowHammer): Alg. 1 / Alg. 2 hyper-parameters (override with --set KEY=VALUE).
goal: train
seed: 0
execution:
  horizon: 80
  on_failure: end
  verify: full
  approach: scripted       # real loop: OMPL handovers failed its 7.5 rad/s^2 acceleration check
  approach_height: 0.04
curriculum:
  episodes_per_round: 4
  train_steps: 4000
  max_rounds: 200
  budget_steps: 400000
  workers: 2
sac:
  hidden: [256, 256]
  gamma: 0.9
  batch_size: 256
  learning_starts: 1000
  updates_per_step: 0.5
  buffer_size: 200000
eval:
  episodes: 8
  every_rounds: 2
