"""``rampnet launch``: the distributed system from one command, and what it leaves on disk.

The launcher hosts the bus, writes one validated config per child
(:mod:`rampnet.launch.child_configs`), starts the coordinator, one agent per meter and the bridge
(:mod:`rampnet.launch.children`),
injects the faults of a :class:`FaultPlan`, and reads the run back as one result
(:mod:`rampnet.launch.distributed_results`) with its fault report.
"""

from rampnet.launch.config import LaunchConfig
from rampnet.launch.fault_plan import FaultPlan
from rampnet.launch.router import run_router
from rampnet.launch.run import LaunchOutput, launch

__all__ = ["FaultPlan", "LaunchConfig", "LaunchOutput", "launch", "run_router"]
