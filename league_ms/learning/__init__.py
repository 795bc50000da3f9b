"""Skill learning: SAC and PPO over batched envs, per-operator replay buffers, skill library.

Import from the submodules (`league_ms.learning.sac`, `.ppo`, `.library`, ...); this package
module stays import-light so that `league_ms.learning.checkpoint` does not pull in the learners.
"""
