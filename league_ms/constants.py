"""Constants of the paper shared by layers that must not import each other (the motion workers
import no simulator module, the task envs no motion planner)."""

APPROACH_HEIGHT = 0.04
"""Metres between a transition primitive's end and the object or placement position of interest
(paper Sec. III-B: "0.04 m higher than the object or placement position")."""
