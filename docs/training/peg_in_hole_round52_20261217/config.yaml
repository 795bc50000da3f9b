task: PegInHole-v0
goal: train
seed: 0
method: league
sim_backend: cpu
num_envs: 1
execution:
  horizon: 80
  on_failure: end
  max_retries: 1
  replan: true
  verify: full
  approach: scripted
  approach_height: 0.04
  no_primitive:
  - Insert
  search: astar
  heuristic: hmax
curriculum:
  episodes_per_round: 4
  train_steps: 4000
  max_rounds: 200
  budget_steps: 200000
  converge_rounds: 1
  pool_size: 2000
  pool_sampling: uniform
  workers: 2
  asynchronous: true
  reward_mode: absorbing
  scripted: []
  frozen: []
  full_state: false
sac:
  hidden:
  - 256
  - 256
  num_critics: 2
  gamma: 0.9
  tau: 0.005
  batch_size: 256
  actor_lr: 0.0003
  critic_lr: 0.0003
  alpha_lr: 0.0003
  init_alpha: 1.0
  autotune: true
  target_entropy: null
  log_std_min: -5.0
  log_std_max: 2.0
  buffer_size: 200000
  learning_starts: 1000
  train_freq: 1
  updates_per_step: 0.5
  seed: 0
eval:
  episodes: 8
  seed: 10000
  every_rounds: 2
  goals: []
init_skills: null
runs_dir: runs
