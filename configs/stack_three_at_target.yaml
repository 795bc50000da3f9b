# LEAGUE on StackThreeAtTarget (real-robot variant): hyper-parameters of Alg. 1 (curriculum) and Alg. 2 (execution).
# Any key can be overridden from the CLI: league-ms train StackAtTarget --set curriculum.train_steps=2000
task: StackThreeAtTarget-v0
goal: train
seed: 0
execution:
  horizon: 60            # H: policy steps per skill
  on_failure: end        # end the episode at the first failed skill (the paper's curriculum)
  verify: full           # F(x_{l-1}, w) subset of PARSE(x*)
  approach: scripted       # real loop: OMPL handovers failed its 7.5 rad/s^2 acceleration check
  approach_height: 0.04
curriculum:
  episodes_per_round: 4  # N
  train_steps: 4000      # K: env steps of SAC per failing skill per round
  max_rounds: 100
  budget_steps: 200000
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
