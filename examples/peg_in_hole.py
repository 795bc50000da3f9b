"""PegInHole with LEAGUE, the first thing to run.

python examples/peg_in_hole.py
    the shipped skills: a few seeded episodes, task progress, a plot and an mp4
python examples/peg_in_hole.py --train 200000
    learn PegInHole from scratch first (hours on 2 cores), then the same
"""

import sys

import tyro

from league_ms.league.example import ExampleConfig, run_example

if __name__ == "__main__":
    sys.exit(run_example("PegInHole", tyro.cli(ExampleConfig)))
