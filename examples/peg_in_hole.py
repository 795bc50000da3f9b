"""PegInHole with LEAGUE: train on a small budget, evaluate every goal, save a video.

python examples/peg_in_hole.py --budget 20000
"""

import tyro

from league_ms.league.example import ExampleConfig, run_example

if __name__ == "__main__":
    run_example("PegInHole", tyro.cli(ExampleConfig))
