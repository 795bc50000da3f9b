"""The paper's baselines (Sec. IV-C), each a `league-ms train TASK --method NAME` runner.

- `sac`     league_ms.baselines.sac:run_sac          flat SAC, full state, staged oracle reward
- `crl`     league_ms.baselines.crl:run_crl          SAC from a reverse curriculum of plan states
- `hrl`     league_ms.baselines.hrl:run_hrl          MAPLE-style DQN over parameterised primitives
- `symb-mp` league_ms.baselines.symb_mp:run_symb_mp  planner + motion primitive + scripted skills
- `symb-rl` league_ms.baselines.symb_rl:run_symb_rl  LEAGUE without the state abstraction

All share LEAGUE's budget accounting (env steps), evaluation (fixed seeds, task progress along
the oracle plan), run directories, metrics records and plots; see league_ms.baselines.common.
Their own hyper-parameters are league_ms.baselines.config.BaselinesConfig.
"""
