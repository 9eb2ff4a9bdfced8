"""How the system reaches dask workers: a worker plugin that carries the packed system's bytes.

The client registers :class:`SystemUpload` with the scheduler once per campaign session. The scheduler keeps
it and hands it to every worker: those connected now and those that connect later (a worker restarted by its
nanny after a crash or a watchdog kill, a machine added to the cluster mid-campaign). Each worker process
writes the bytes once into its own temporary folder (:func:`~.worker._system_file`); the tasks then carry only
the system's SHA-256. So the workers need no shared file system, and a campaign does not lose its system when
every worker that held a copy dies (data scattered to the workers would be lost with them). Unregistering the
plugin at the end of the session removes the copies.

Only imported in dask mode (``distributed`` is needed).
"""

from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin

from .worker import _forget, _system_file


class SystemUpload(WorkerPlugin):
    """The packed system (``.ssp`` bytes), written into each worker process's temporary folder on set-up."""

    idempotent = False

    def __init__(self, name: str, sha256: str, data: bytes):
        self.name, self.sha256, self.data = name, sha256, data

    def setup(self, worker=None):
        _system_file(self.data, self.sha256, self.name)

    def teardown(self, worker=None):
        _forget(self.sha256, self.name)
