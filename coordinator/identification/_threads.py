"""Limit BLAS threads around numerical work (small problems run fastest single-threaded)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from rampnet.common.checks import config_integer

__all__ = ["blas_limit"]


@contextlib.contextmanager
def blas_limit(threads: int | None) -> Iterator[None]:
    """Within the block, BLAS uses at most ``threads`` threads (None: leave it alone)."""
    if threads is None:
        yield
        return
    config_integer("fit", "blas_threads", threads, low=1)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=threads, user_api="blas"):
        yield
