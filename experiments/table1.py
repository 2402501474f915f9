"""Reproduce the paper's Table I: paired rendered searches without and with attention.

    python experiments/table1.py --episodes 1000 --out results/table1            # big run
    python experiments/table1.py --episodes 8 --out /tmp/t1 --resume             # continue one

The same as ``jaxsearch table1`` (see ``jaxsearch.table1`` for what is run and written).
"""

import sys

from jaxsearch.cli import main

if __name__ == "__main__":
    sys.exit(main(["table1", *sys.argv[1:]]))
