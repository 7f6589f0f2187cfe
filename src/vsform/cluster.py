"""A dask.distributed client for the parameter studies that go to a cluster (``vsform sweep --dask``,
``vsform tune --dask``): a scheduler at an address, or ``local``, an embedded cluster on 127.0.0.1.

dask is the optional extra ``[cluster]``; it is imported only when a study is sent to it.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from typing import Any

from vsform.errors import ScenarioError


@contextlib.contextmanager
def dask_client(address: str, workers: int | None = None) -> Iterator[Any]:
    """A ``distributed.Client`` connected to ``address``, or to a local cluster of ``workers`` processes
    (default: the CPU count; one thread each, no dashboard, bound to 127.0.0.1) when ``address`` is
    ``"local"``; the local cluster is closed when the block ends.

    Raises
    ------
    ScenarioError
        When dask.distributed is not installed.
    """
    try:  # optional extra [cluster]: only a study sent to Dask needs it
        from distributed import Client, LocalCluster
    except ImportError:
        raise ScenarioError("--dask needs dask.distributed: pip install 'vsform[cluster]'") from None
    cluster = None
    if address == "local":
        cluster = LocalCluster(host="127.0.0.1", n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=None)
        address = cluster.scheduler_address
    try:
        with Client(address) as client:
            yield client
    finally:
        if cluster is not None:
            cluster.close()
