"""MakeCoffee with LEAGUE, the first thing to run.

python examples/make_coffee.py
    the shipped skills: a few seeded episodes, task progress, a plot and an mp4
python examples/make_coffee.py --train 200000
    learn MakeCoffee from scratch first (hours on 2 cores), then the same
"""

import sys

import tyro

from league_ms.league.example import ExampleConfig, run_example

if __name__ == "__main__":
    sys.exit(run_example("MakeCoffee", tyro.cli(ExampleConfig)))
