"""Parameter-shared PPO on the ramp-metering ParallelEnv: ``rampnet train`` as a script.

The program is :mod:`rampnet.train.marl` (the options, what they mean and the files written into
``--out`` are in its docstring; ``rampnet train --help`` lists them); this script runs it with
its own command line, so these two do the same::

    python examples/train_marl.py --scenario corridor:3 --timesteps 6000 --out results/marl
    rampnet train --scenario corridor:3 --timesteps 6000 --out results/marl

More::

    python examples/train_marl.py --scenario glendale --budget-s 3600 --timesteps 1000000 \
        --out results/marl_glendale    # about an hour of training, whole episodes
    python examples/train_marl.py --trainer rllib --scenario glendale --action residual \
        --runners 2 --budget-s 3600 --out results/rllib_glendale

It needs the ``marl`` extra (``pip install 'rampnet[marl]'``; ``--trainer rllib`` also the
``scale`` extra).
"""

from __future__ import annotations

import sys

from rampnet.train.marl import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
