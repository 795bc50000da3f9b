# LEAGUE on StackAtTarget on one CUDA GPU: configs/stack_at_target.yaml scaled to 256 envs.
#   league-ms train StackAtTarget --config configs/gpu/stack_at_target.yaml
# Steps and episodes are counted over the envs that run, so the budget, K and N below mean
# what they mean on the CPU; they are just 256 times larger.
task: StackAtTarget-v0
goal: train
seed: 0
sim_backend: gpu
num_envs: 256
execution:
  horizon: 60
  on_failure: end
  verify: full
  approach: scripted       # OMPL plans per env on the CPU: the waypoints keep 256 envs moving
  approach_height: 0.04
curriculum:
  episodes_per_round: 256  # N: one batch of task executions
  train_steps: 51200       # K: 200 batched SkillEnv steps per failing skill per round
  max_rounds: 100
  budget_steps: 20000000
  pool_size: 20000
  pool_sampling: uniform
sac:
  hidden: [256, 256]
  gamma: 0.9
  batch_size: 1024
  learning_starts: 10000
  updates_per_step: 0.05   # 12.8 updates owed per batched step of 256 envs ...
  max_updates_per_step: 4  # ... done as 4 updates on 3.2x larger minibatches
  buffer_size: 1000000
eval:
  episodes: 256
  every_rounds: 1
