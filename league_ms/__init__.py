"""league_ms: LEAGUE on ManiSkill3."""

__version__ = "0.1.0"
