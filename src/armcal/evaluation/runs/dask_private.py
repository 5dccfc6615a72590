"""The private local Dask cluster of a suite run: TLS with temporary credentials, 127.0.0.1
only, and no HTTP server at all unless the dashboard is asked for.

``distributed`` starts an HTTP server in the scheduler and in every worker whatever the
dashboard settings (``dashboard_address=None`` still listens, on 8787 or a random port), and
it would serve its diagnostic pages to any local user. Here the scheduler and worker classes
never start one (:meth:`start_http_server` is a no-op), so no port serves HTTP at any moment
of the run. Imported only for ``--executor dask``.
"""

from __future__ import annotations

from distributed import LocalCluster, Nanny, Scheduler, Worker


class _NoHTTP:
    """Mixin: a ``distributed`` server node that starts no HTTP server."""

    def start_http_server(self, routes, dashboard_address, default_port=0, ssl_options=None):
        """Make the (never served) application ``distributed`` expects, and no server."""
        from distributed.http.routing import RoutingApplication

        self.http_application = RoutingApplication(routes)
        self.http_server = None


class QuietScheduler(_NoHTTP, Scheduler):
    """A scheduler without an HTTP server."""


class QuietWorker(_NoHTTP, Worker):
    """A worker without an HTTP server (runs in the nanny's child process)."""


class QuietNanny(Nanny):
    """A nanny whose worker process is a :class:`QuietWorker` (the nanny itself serves no
    HTTP)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("worker_class", QuietWorker)
        super().__init__(*args, **kwargs)


class QuietCluster(LocalCluster):
    """A ``LocalCluster`` of :class:`QuietNanny` workers whose scheduler is a
    :class:`QuietScheduler` (``dashboard=False``: nothing in it listens for HTTP) or serves
    the dashboard on 127.0.0.1:8787 (``dashboard=True``; the workers still serve none)."""

    def __init__(self, dashboard: bool = False, **kwargs):
        self._quiet_scheduler = not dashboard
        kwargs.update(worker_class=QuietNanny, processes=True, worker_dashboard_address=None,
                      dashboard_address="127.0.0.1:8787" if dashboard else None)
        super().__init__(**kwargs)

    async def _start(self):
        if self._quiet_scheduler and self.scheduler is None and self.scheduler_spec:
            self.scheduler_spec = {**self.scheduler_spec, "cls": QuietScheduler}
        await super()._start()


def private_cluster(workers: int, security, dashboard: bool):
    """The run's local cluster: ``workers`` single-threaded worker processes, TLS with
    ``security``, 127.0.0.1 only; the dashboard on 127.0.0.1:8787 with ``dashboard``, else
    no HTTP server anywhere."""
    return QuietCluster(dashboard=dashboard, n_workers=workers, threads_per_worker=1,
                        host="127.0.0.1", protocol="tls://", security=security)
