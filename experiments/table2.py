"""The paper's Table II (known against unknown boundaries), as ``jaxsearch table2``.

    python experiments/table2.py --episodes 1000 --out results/table2 --resume

takes the same flags (``--help``); the committed run's command is in results/table2/README.md.
"""

import sys

from jaxsearch.cli import main

if __name__ == "__main__":
    sys.exit(main(["table2", *sys.argv[1:]]))
