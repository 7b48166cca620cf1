"""rampnet: coordinated freeway ramp metering on SUMO, with local agents and an MPC coordinator.

One installed name. The repository keeps the design's folders at its top level (``common/``,
``sim/``, ``agents/``, ``coordinator/``, ``networks/``); they are linked into this package, so
what is imported is ``rampnet.sim``, ``rampnet.agents`` and so on. The floors, each importing only
the floors below it (checked by ``lint-imports``)::

    rampnet.cli                         the command line: one subcommand per job
       |
    rampnet.compare | rampnet.launch | rampnet.train
       |    in-process comparisons, the distributed system on a Zenoh bus, training commands
    rampnet.report                      a results folder as an HTML page (never simulates)
    rampnet.results                     the results folder every run command writes
    rampnet.plots                       the PNG views of a results folder
    rampnet.control                     controller specs, step controllers, one episode, preflight,
       |                                trained policies (rampnet.control.policies)
    ------------------------------------------------------------------------------------------
    rampnet.sim | rampnet.agents | rampnet.coordinator
       |    the SUMO world and bridge | local laws and the agent process | identification + MPC
    rampnet.networks                    bundled networks and scenario files
    rampnet.common                      errors, the scenario schema, the wire protocol

One control step k, as the loop runs in ``launch`` (``compare`` runs the same laws in-process)::

    sim.bridge --Measurement(k)--> agents.agent_process --ALINEA rate at once
        |                       \\--> coordinator.process --SINDYc model, MPC--> Plan(k)
        |                                                                         |
        +<--- Applied(k): the plan's rate if fresh and valid, else ALINEA <-------+

Importing ``rampnet`` imports nothing else: each room's face is its own ``__init__``
(``from rampnet.compare import run_comparison``, ``from rampnet.control import ControllerSpec``,
``from rampnet.networks import load_scenario``, ``from rampnet.sim import parallel_env``).
"""

__version__ = "0.2.0"
