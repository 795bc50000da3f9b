"""Tests of league_ms.symbolic: structs, parse, PDDL I/O, grounding and search."""
