"""``rampnet train`` and ``rampnet recipe``: what trains a policy or makes a model.

* :mod:`rampnet.train.marl`: ``rampnet train``, parameter-shared PPO on the ramp-metering
  ParallelEnv, with Stable-Baselines3 in this process (:mod:`rampnet.train.sb3`) or with RLlib
  on Ray (:mod:`rampnet.train.rllib`, ``--trainer rllib``). The trainers come with the ``marl``
  extra (``pip install 'rampnet[marl]'``; RLlib also with the ``scale`` extra) and are imported
  only when training starts, so the command line stays fast without them.
* :mod:`rampnet.train.recipe`: ``rampnet recipe``, the recipe of the models rampnet ships:
  ALINEA training runs with dither, identification and validation of a SINDYc and a DMDc model,
  and, when both are accepted, the copy into the bundled models folder.

``examples/train_marl.py`` and ``examples/make_glendale_model.py`` run the same programs.
"""
