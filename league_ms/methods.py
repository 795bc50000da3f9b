"""Training methods selectable as `league-ms train TASK --method NAME`.

Each entry is `run(cfg: LeagueConfig, run: RunDir, resume: bool, progress: bool) -> state`, where
the state has `round`, `env_steps`, `converged` and `wall_s`, and the run's metrics.jsonl holds
"round" and "eval" records as league_ms.league.curriculum writes them (the plots and reports
read those). Baselines register here (league_ms.baselines).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

# name -> "module:function", imported on use so `league-ms train` loads only what it runs
METHODS: dict[str, str] = {
    "league": "league_ms.league.curriculum:run_curriculum",
    "sac": "league_ms.baselines.sac:run_sac",
    "crl": "league_ms.baselines.crl:run_crl",
    "hrl": "league_ms.baselines.hrl:run_hrl",
    "symb-mp": "league_ms.baselines.symb_mp:run_symb_mp",
    "symb-rl": "league_ms.baselines.symb_rl:run_symb_rl",
}


def method_runner(name: str) -> Callable[..., Any]:
    if name not in METHODS:
        raise KeyError(f"unknown method {name!r}; methods: {', '.join(METHODS)}")
    module, func = METHODS[name].split(":")
    return getattr(importlib.import_module(module), func)
