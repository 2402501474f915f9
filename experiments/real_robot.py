"""Real-robot sessions: the same as ``jaxsearch robot ...`` (see ``jaxsearch.robot.cli``).

python experiments/real_robot.py run --config robot.json
python experiments/real_robot.py record-sim --scene office1 --steps 20 --out sessions/sim1
python experiments/real_robot.py replay sessions/sim1
"""

import sys

from jaxsearch.cli import main

if __name__ == "__main__":
    sys.exit(main(["robot", *sys.argv[1:]]))
