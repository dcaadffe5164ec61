"""Dask distributed as the engine of the commands that scale out (``--scheduler``).

``simulate``, ``evaluate``, ``benchmark`` and ``tune`` take ``--scheduler
ADDRESS`` (a running ``dask scheduler``, e.g. ``tcp://host:8786``) or
``--scheduler local:N`` (a :class:`distributed.LocalCluster` of ``N`` worker
processes on this machine, one thread each). Without the flag they run as
before, on local processes. This module owns the parts every command shares:

* :func:`parse_scheduler` reads the option and refuses anything else with one
  line naming the value;
* :func:`connect` starts the local cluster or connects to the scheduler, with a
  timeout, and turns "cannot connect" into :class:`ClusterError` naming the
  address;
* :func:`run_tasks` sends one task per item (a shard of runs, a trial worker,
  ...), retries a task whose worker died or that raised, and returns the
  results in the order of the items, with a progress callback.

What goes over the network: the task's arguments and its result, serialised
by Dask (msgpack for the protocol, cloudpickle for the function reference and
its arguments: a Dask cluster must only be reachable by people you trust, as
the Dask documentation says). Files are never sent: every worker reads its
inputs from and writes its outputs to a path or fsspec URL that it can reach
itself (a shared file system or an object store), so a task's output is on
disk, atomically, before its result reaches the client.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from distributed import Client

T = TypeVar("T")
R = TypeVar("R")

DEFAULT_CONNECT_TIMEOUT_S = 10.0
"""How long :func:`connect` waits for a scheduler before giving up (s); the environment variable
``ROADSURFACE_SCHEDULER_TIMEOUT`` (seconds) overrides it."""

TIMEOUT_ENV = "ROADSURFACE_SCHEDULER_TIMEOUT"

DEFAULT_RETRIES = 3
"""How many times a task that raised is sent again (a worker that dies is handled by the
scheduler itself: its tasks go to other workers, up to ``distributed.scheduler.allowed-failures``)."""

_LOCAL_RE = re.compile(r"^local:(\d+)$")
_ADDRESS_RE = re.compile(r"^(tcp|tls|inproc|ws|wss|ucx)://\S+$|^[A-Za-z0-9_.\-\[\]:]+:\d+$")


class ClusterError(RuntimeError):
    """The scheduler cannot be reached, the option is malformed, or a task failed for good."""


@dataclass(frozen=True)
class SchedulerSpec:
    """What ``--scheduler`` asked for: a local cluster of ``n_workers`` or a scheduler ``address``."""

    text: str
    n_workers: int | None = None
    address: str | None = None

    @property
    def is_local(self) -> bool:
        """Whether a :class:`~distributed.LocalCluster` is started for the command."""
        return self.n_workers is not None


def parse_scheduler(text: str) -> SchedulerSpec:
    """Read ``--scheduler``: ``local:N`` (N >= 1) or a scheduler address.

    An address is ``protocol://host:port`` (``tcp``, ``tls``, ``ws``, ``wss``,
    ``ucx``, ``inproc``) or ``host:port`` (then ``tcp``).

    Raises
    ------
    ClusterError
        For anything else, naming the value.

    Example
    -------
    >>> parse_scheduler("local:2").n_workers
    2
    >>> parse_scheduler("10.0.0.5:8786").address
    'tcp://10.0.0.5:8786'
    """
    value = text.strip()
    m = _LOCAL_RE.match(value)
    if m:
        n = int(m.group(1))
        if n < 1:
            raise ClusterError(f"--scheduler {text!r}: a local cluster needs at least 1 worker (local:1, local:2, ...)")
        return SchedulerSpec(value, n_workers=n)
    if _ADDRESS_RE.match(value):
        return SchedulerSpec(value, address=value if "://" in value else f"tcp://{value}")
    raise ClusterError(
        f"--scheduler {text!r}: expected local:N (a local cluster of N workers) or a scheduler address "
        "such as tcp://host:8786")


@contextlib.contextmanager
def connect(scheduler: str | SchedulerSpec, *, timeout_s: float | None = None,
            memory_limit: str | None = None) -> Iterator[Client]:
    """A :class:`distributed.Client` for ``scheduler``, closed (and a local cluster shut down) on exit.

    Parameters
    ----------
    scheduler : str or SchedulerSpec
        ``local:N`` or an address (:func:`parse_scheduler`).
    timeout_s : float, optional
        Seconds to wait for the scheduler (default: ``$ROADSURFACE_SCHEDULER_TIMEOUT``
        or :data:`DEFAULT_CONNECT_TIMEOUT_S`).
    memory_limit : str, optional
        Memory limit of each local worker (Dask's ``memory_limit``, e.g.
        ``"4GiB"``); default: the machine's memory shared among the workers.

    Raises
    ------
    ClusterError
        When the scheduler does not answer within ``timeout_s``, naming it.
    """
    spec = parse_scheduler(scheduler) if isinstance(scheduler, str) else scheduler
    if timeout_s is None:
        timeout_s = _env_timeout()
    from distributed import Client, LocalCluster

    if spec.is_local:
        cluster = LocalCluster(n_workers=spec.n_workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR,
                               memory_limit=memory_limit or "auto")
        try:
            with Client(cluster, timeout=timeout_s) as client:
                yield client
        finally:
            cluster.close()
        return
    try:
        client = Client(spec.address, timeout=timeout_s)
    except (OSError, TimeoutError) as exc:
        raise ClusterError(
            f"--scheduler {spec.text}: no Dask scheduler answered at {spec.address} within {timeout_s:g} s "
            f"({_one_line(exc)}); start one with `dask scheduler` and workers with `dask worker {spec.address}`"
        ) from None
    try:
        yield client
    finally:
        client.close()


def _env_timeout() -> float:
    text = os.environ.get(TIMEOUT_ENV, "").strip()
    if not text:
        return DEFAULT_CONNECT_TIMEOUT_S
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value > 0:
        raise ClusterError(f"{TIMEOUT_ENV}={text!r}: expected a positive number of seconds")
    return value


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def n_workers(client: Client) -> int:
    """Workers the scheduler knows now (at least 1)."""
    return max(1, len(client.scheduler_info(n_workers=-1).get("workers", {})))


def run_tasks(client: Client, fn: Callable[[T], R], items: Sequence[T], *, keys: Sequence[str] | None = None,
              retries: int = DEFAULT_RETRIES, progress: Callable[[int, int], None] | None = None) -> list[R]:
    """Run ``fn(item)`` for every item on the cluster; the results in the order of ``items``.

    Each item is one task with a stable key (``keys``, e.g. the run ids of a
    shard), so the scheduler's dashboard and logs name it. A task that raises
    is sent again up to ``retries`` times; a task whose worker dies is
    rescheduled on another worker by the scheduler. ``fn`` must be a
    module-level function (importable on the workers) and idempotent: a
    retried task writes the same files again.

    Parameters
    ----------
    client : distributed.Client
        From :func:`connect`.
    fn : callable
        The task.
    items : sequence
        One argument per task.
    keys : sequence of str, optional
        Task names, as many as ``items``; a random suffix keeps them unique per call.
    retries : int
        Retries of a task that raised.
    progress : callable, optional
        Called with ``(done, total)`` after every finished task.

    Raises
    ------
    ClusterError
        When a task fails for good (after its retries, or after its worker
        died too often), naming the task and its error.
    """
    from distributed import as_completed
    from distributed.utils import key_split

    if keys is not None and len(keys) != len(items):
        raise ValueError(f"{len(items)} items but {len(keys)} keys")
    import uuid

    tag = uuid.uuid4().hex[:8]
    names = [f"{k}-{tag}" for k in keys] if keys is not None else [f"{key_split(getattr(fn, '__name__', 'task'))}-{i}-{tag}"
                                                                    for i in range(len(items))]
    futures = [client.submit(fn, item, key=name, retries=retries, pure=False)
               for item, name in zip(items, names, strict=True)]
    index = {f.key: i for i, f in enumerate(futures)}
    results: list[Any] = [None] * len(futures)
    done = 0
    try:
        for fut in as_completed(futures):
            i = index[fut.key]
            try:
                results[i] = fut.result()
            except Exception as exc:
                what = keys[i] if keys is not None else f"task {i}"
                raise ClusterError(f"{what}: failed on the cluster: {type(exc).__name__}: {_one_line(exc)}") from exc
            done += 1
            if progress is not None:
                progress(done, len(futures))
    finally:
        client.cancel([f for f in futures if not f.done()])
    return results
