"""The ``rampnet`` command line: one subcommand per job (``compare``, ``launch``, ``identify``,
``report``, ``train``, ``scenarios``, ``inspect``, ``check``) and the processes of the distributed
runtime (``agent``, ``coordinator``, ``bridge``, ``router``).

``main`` is the console script; ``python -m rampnet.cli`` runs it too (how the launcher starts its
children).
"""

from rampnet.cli.main import main

__all__ = ["main"]
