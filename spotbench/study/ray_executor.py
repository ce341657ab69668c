"""Jobs as Ray tasks, for a study that outgrows one machine.

Every job is one task that asks Ray for the cores it keeps busy (`Job.cpus`) and a GPU where it
trains on CUDA (`Job.gpus`); Ray retries a task whose worker process or node dies
(`max_retries`), and the retry resumes the run from its last checkpoint, since jobs are
idempotent and locked per output folder. Without an address, Ray starts a local instance on this
machine (its dashboard and logs as usual); with `auto` or HOST:PORT it joins a running cluster
(`ray start --head` on one node, `ray start --address=HOST:PORT` on the others). Every node needs
spotbench installed and the study directory on a filesystem that all nodes see at the same path.

What Ray cannot retry stops the study with one line (StudyStopped) naming what died and saying
that rerunning the same command resumes it: the head of the cluster (its GCS silent for
HEAD_GRACE_S; Ray's driver would otherwise end the process after a minute with a C++ log line),
this machine's raylet (LocalRayletDiedError), or a job whose worker or node died on every retry.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Callable, Sequence
from typing import Any

from spotbench.errors import UsageError
from spotbench.study.jobs import Job, execute_job

CONNECT_TIMEOUT_S = 5.0
PROBE_S = 2.0
"""How often the driver, while it waits for jobs, checks that the cluster's head still answers."""
HEAD_GRACE_S = 10.0
"""How long the head (its GCS) may not answer before the study stops: Ray's own driver would
otherwise end the process after 60 s with a C++ log line ("Failed to connect to GCS")."""


def check_reachable(address: str, source: str = "--ray-address") -> None:
    """Fail at once on an address nothing listens on (Ray itself retries it for minutes)."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit():
        raise UsageError(f"{source} {address!r}: expected auto, HOST:PORT or ray://HOST:PORT")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise UsageError(f"{source} {address}: cannot reach a Ray cluster there ({exc.strerror or exc})") from None


def resolve_address(address: str | None) -> str:
    """What to pass to ray.init: 'local' (a new instance on this machine, even beside a running
    one) or the reachable address of a cluster to join. RAY_ADDRESS, which users of Ray expect
    to work, stands in for a missing or `auto` address; `auto` is otherwise looked up as Ray does
    it (Ray is pinned, so its lookup is stable), so that a missing cluster is an error before
    anything is written, not a wait."""
    from_env = os.environ.get("RAY_ADDRESS") if address in (None, "auto") else None
    if address is None and not from_env:
        return "local"
    if address not in (None, "auto"):
        check_reachable(address)
        return address
    from ray._private.services import canonicalize_bootstrap_address

    source = "RAY_ADDRESS" if from_env else "--ray-address"
    try:
        resolved = canonicalize_bootstrap_address("auto")
    except ConnectionError:
        raise UsageError(
            f"{source} {from_env or address}: no running Ray cluster found (start one with `ray start --head`)"
        ) from None
    except ValueError as exc:
        raise UsageError(f"{source}: {exc}") from None
    if resolved is None:  # RAY_ADDRESS=local
        return "local"
    check_reachable(resolved, source)
    return resolved


class RayExecutor:
    """Jobs as Ray tasks on a local instance (address None) or a cluster ('auto', HOST:PORT)."""

    def __init__(self, address: str | None = None, max_retries: int = 3) -> None:
        import ray  # noqa: F401  (without the ray extra: the CLI's one-line error, before anything is written)

        self.address, self.max_retries = resolve_address(address), max_retries

    def run(self, jobs: Sequence[Job], on_done: Callable[[Job, str], None]) -> None:
        import ray

        started = not ray.is_initialized()
        if started:
            ray.init(address=self.address)
        pending: dict[Any, Job] = {}
        lost = False
        try:
            _check_resources([n["Resources"] for n in ray.nodes() if n["Alive"]], jobs)
            task = ray.remote(execute_job)
            for job in jobs:
                options = {
                    "num_cpus": job.cpus,
                    "num_gpus": job.gpus,
                    "max_retries": self.max_retries,
                    "name": f"spotbench {job.label}",
                }
                pending[task.options(**options).remote(job)] = job
            head = _Head(ray.get_runtime_context().gcs_address)
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1, timeout=PROBE_S)
                if not done:
                    head.check()
                for ref in done:
                    job = pending.pop(ref)
                    on_done(job, _result(ray, ref, job, self.max_retries))
        except StudyStopped as exc:
            lost = exc.cluster_gone
            raise
        except (ray.exceptions.RaySystemError, ray.exceptions.RpcError, ConnectionError) as exc:
            lost = True
            raise StudyStopped(f"the study lost its Ray cluster ({_reason(exc)})") from None
        finally:
            if not lost:  # with the cluster gone, cancelling would wait for it
                for ref in pending:
                    ray.cancel(ref)
            if started:
                ray.shutdown()


class StudyStopped(UsageError):
    """What the study needs of Ray is gone (`cluster_gone`: the head or this machine's raylet), or
    Ray gave up on a job: the study stops with one line; every job is idempotent, so rerunning the
    same command resumes it."""

    def __init__(self, what: str, cluster_gone: bool = True) -> None:
        super().__init__(f"{what}; the study stopped: rerun the same command to resume it (finished runs are kept)")
        self.cluster_gone = cluster_gone


class _Head:
    """The cluster's head, as this driver sees it: its GCS answers a TCP connection, or, for
    HEAD_GRACE_S in a row, it does not (then the study stops with one line)."""

    def __init__(self, gcs_address: str) -> None:
        self.address = gcs_address
        self.silent_since: float | None = None

    def check(self) -> None:
        import time

        host, _, port = self.address.rpartition(":")
        try:
            socket.create_connection((host.strip("[]"), int(port)), timeout=PROBE_S).close()
            self.silent_since = None
        except OSError as exc:
            now = time.monotonic()
            self.silent_since = self.silent_since or now
            if now - self.silent_since >= HEAD_GRACE_S:
                raise StudyStopped(
                    f"the head of the Ray cluster is gone (its GCS at {self.address} has not answered for "
                    f"{HEAD_GRACE_S:g} s: {exc.strerror or exc})"
                ) from None


def _reason(exc: BaseException) -> str:
    """An exception as a few words on one line: its type and the first line of its message."""
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return type(exc).__name__ + (f": {first[:160]}" if first else "")


def _result(ray: Any, ref: Any, job: Job, retries: int) -> str:
    """The task's return value; a user's mistake found on a worker stays a one-line error, and so
    does a lost raylet, node or worker (Ray retried the job `retries` times before giving up on a
    lost worker or node)."""
    e = ray.exceptions
    try:
        return ray.get(ref)
    except e.RayTaskError as exc:
        if isinstance(exc.cause, UsageError):
            raise exc.cause from None
        raise
    except e.LocalRayletDiedError as exc:
        raise StudyStopped(f"the Ray raylet of this machine died ({_reason(exc)})") from None
    except (e.NodeDiedError, e.WorkerCrashedError, e.OutOfMemoryError, e.ObjectLostError) as exc:
        raise StudyStopped(
            f"Ray gave up on {job.label} after {retries + 1} attempts: {_reason(exc)} "
            "(a node or worker process died, or was killed for memory)",
            cluster_gone=False,
        ) from None


def _check_resources(nodes: list[dict[str, float]], jobs: Sequence[Job]) -> None:
    """Refuse jobs that no node could ever run (Ray would wait for them forever)."""
    most = max((n.get("CPU", 0.0) for n in nodes), default=0.0)
    need = max(job.cpus for job in jobs)
    if need > most:
        raise UsageError(
            f"a run asks for {need} CPUs (--workers {need}) but the largest Ray node has {most:g}: lower --workers"
        )
    if any(job.gpus for job in jobs) and not any(n.get("GPU", 0.0) >= 1 for n in nodes):
        raise UsageError("--device cuda: no node of the Ray cluster has a GPU")
