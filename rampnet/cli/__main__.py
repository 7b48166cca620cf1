"""``python -m rampnet.cli``: the ``rampnet`` command (how the launcher starts its children)."""

import sys

from rampnet.cli.main import main

sys.exit(main())
