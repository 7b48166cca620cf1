"""``rampnet compare``: every controller on every seed, in-process, into one results folder.

Runs execute on a local process pool or on Ray (:mod:`rampnet.compare.executors`); an MPC without a
model file gets one identified first from ALINEA training runs.
"""

from rampnet.compare.executors import ExecutorSpec, open_executor
from rampnet.compare.run import CompareOutput, RunsFailedError, run_comparison

__all__ = ["CompareOutput", "ExecutorSpec", "RunsFailedError", "open_executor", "run_comparison"]
