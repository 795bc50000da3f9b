"""Benchmarks behind `league-ms bench ...`: each module has a typed config and `main(cfg)`."""
