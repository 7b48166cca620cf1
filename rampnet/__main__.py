"""``python -m rampnet``: the ``rampnet`` command."""

import sys

from rampnet.cli.main import main

sys.exit(main())
