"""Preloaded into every LocalCluster worker process (``preload=["pipeline._worker_setup"]``).

Ctrl-C in a terminal sends SIGINT to the whole foreground process group, worker processes
included. Each worker's asyncio runner then raised KeyboardInterrupt and printed a
traceback per worker, burying the command's one line ("error: interrupted; rerun the same
command to resume"). The workers ignore SIGINT instead: the coordinating process catches
it and closes the cluster, which stops them.
"""

from __future__ import annotations

import signal


def dask_setup(worker) -> None:  # noqa: ARG001 - the preload hook's signature
    """Runs in the worker process at start-up, on its main thread."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
