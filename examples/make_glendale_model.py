"""Regenerate the models rampnet ships for its own `glendale` network: ``rampnet recipe``.

The program is :mod:`rampnet.train.recipe` (``rampnet recipe --help`` lists the options); this
script runs it with its own command line and the same defaults (glendale, seeds 101–110, dither
150 veh/h, 2 jobs, ``results/glendale_model``, shipped into ``networks/models/`` when the
validation accepts both models)::

    python examples/make_glendale_model.py --dither 150 --jobs 2

The shipped models were made from recorded runs of seeds 101–110::

    python examples/make_glendale_model.py --data results/train_new/trajectories \
        --holdout 109,110

Each training run is 1.5 h of traffic (about 3–7 min of wall time on 2 cores).
"""

from __future__ import annotations

import sys

from rampnet.train.recipe import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
