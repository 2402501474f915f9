"""``python -m jaxsearch.cli``: the same as the ``jaxsearch`` command."""

import sys

from jaxsearch.cli.main import main

sys.exit(main())
