# The paper's experiments at full scale: 4 tasks x 6 methods x 5 seeds (Fig. 4, Table I) plus the
# MakeCoffee transfer from StowHammer skills (Fig. 7), for a GPU machine or a Ray cluster:
#   league-ms sweep configs/sweeps/full.yaml --backend ray --address auto
#   league-ms report sweeps/full --workers 8
# Every run uses the GPU simulator with 64 batched envs; four runs share one GPU (gpus_per_run).
# The sweep directory must be on storage that every Ray node sees.
name: full
tasks: [StackAtTarget, StowHammer, PegInHole, MakeCoffee]
methods: [league, sac, crl, hrl, symb-mp, symb-rl]
seeds: [0, 1, 2, 3, 4]
overrides:
  - sim_backend=gpu
  - num_envs=64
  - curriculum.budget_steps=2000000
  - curriculum.max_rounds=1000
  - eval.episodes=64
  - eval.every_rounds=2
task_overrides:
  StackAtTarget: "curriculum.budget_steps=1000000"
method_overrides:
  symb-mp: "eval.episodes=128"
baselines:
  symb_mp: {approach: motion}
transfer:
  source: StowHammer
  target: MakeCoffee
  method: league
  label: league-transfer
report:
  episodes: 64
cpus_per_run: 2
gpus_per_run: 0.25
