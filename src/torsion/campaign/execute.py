"""Members on dask.distributed: a LocalCluster (one single-threaded worker process per core) by
default, or any running scheduler (``tcp://host:port``: a lab's cluster, dask-jobqueue on SLURM,
``dask scheduler`` + ``dask worker`` by hand). Workers must import the same torsion (the same
venv); each member is one task (torsion.campaign.member.run_member), and each row is handed to
``on_row`` in the client as soon as its member finishes.
"""
from __future__ import annotations

import logging
import os
import sys
import time
from collections.abc import Callable, Iterable
from typing import Any, TextIO

from torsion.campaign.member import Member, run_member
from torsion.errors import TorsionError


class ExecutionError(TorsionError, RuntimeError):
    """The scheduler cannot be reached or has no workers."""


class Progress:
    """members done, failed, rate and ETA in wall seconds: a line per member, at most every
    ``every_s`` (and always the last one).

    Members of different laws cost very different times (an SMC member at 1e-4 s: seconds; a P
    member: a fraction of a second), so the ETA is per law: the members left of each law times
    that law's mean compute time so far, over the workers; while a law has no finished member yet
    the line says so and counts it at the mean of the others (a lower bound, marked ">=")."""

    def __init__(self, total: int, already: int, every_s: float = 2.0, stream: TextIO = sys.stderr,
                 laws: Iterable[str] = ()) -> None:
        self.total, self.already, self.every_s, self.stream = total, already, every_s, stream
        self.done = self.failed = 0
        self.workers = 0                               # set once the cluster is up
        self.left: dict[str, int] = {}
        for law in laws:
            self.left[law] = self.left.get(law, 0) + 1
        self.spent: dict[str, list[float]] = {}        # law -> [compute s summed, members]
        self.t0 = time.monotonic()
        self._last = -1e9

    def rate(self) -> float:
        dt = time.monotonic() - self.t0
        return self.done / dt if dt > 0 else 0.0

    def eta_s(self) -> tuple[float, list[str]]:
        """(wall seconds left, the laws not timed yet)."""
        timed = {law: s / n for law, (s, n) in self.spent.items() if n}
        if not self.left or not timed:             # no per-law times: the overall rate
            r = self.rate()
            left = self.total - self.already - self.done
            return (left / r if r > 0 else float("inf")), []
        mean = sum(timed.values()) / len(timed)
        untimed = sorted(law for law, n in self.left.items() if n and law not in timed)
        work = sum(n * timed.get(law, mean) for law, n in self.left.items())
        return work / max(self.workers, 1), untimed

    def line(self) -> str:
        n = self.already + self.done
        eta, untimed = self.eta_s()
        when = "n/a" if eta == float("inf") else f"{'>= ' if untimed else ''}{eta:.0f} s"
        note = f" ({', '.join(untimed)} not timed yet)" if untimed else ""
        return (f"[campaign] {n}/{self.total} members done ({self.failed} failed), "
                f"{60 * self.rate():.1f} members/min, ETA {when}{note}")

    def update(self, ok: bool, law: str | None = None, compute_s: float | None = None) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        if law is not None:
            if self.left.get(law):
                self.left[law] -= 1
            if compute_s is not None:
                s = self.spent.setdefault(law, [0.0, 0])
                s[0] += float(compute_s)
                s[1] += 1
        now = time.monotonic()
        if now - self._last >= self.every_s or self.already + self.done == self.total:
            self._last = now
            print(self.line(), file=self.stream, flush=True)


def client_for(workers: int | None, scheduler: str | None) -> tuple[Any, Any]:
    """(client, cluster or None) for the options; the caller closes both."""
    from dask.distributed import Client, LocalCluster
    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as err:
            raise ExecutionError(f"cannot reach the dask scheduler at {scheduler}: {err}") from None
        if not client.scheduler_info().get("workers"):
            try:
                client.wait_for_workers(1, timeout=30)
            except TimeoutError:
                client.close()
                raise ExecutionError(f"the dask scheduler at {scheduler} has no workers (waited 30 s)") from None
        return client, None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                           silence_logs=logging.ERROR)
    return Client(cluster), cluster


def execute(members: Iterable[Member], run: int, on_row: Callable[[dict[str, Any]], None], progress: Progress, *,
            workers: int | None = None, scheduler: str | None = None, tag: str = "") -> dict[str, Any]:
    """Run ``members``; returns the number of workers used, the start-up wall time (cluster up)
    and the wall time from then to the last row, s."""
    from dask.distributed import as_completed
    members = list(members)
    t0 = time.monotonic()
    client, cluster = client_for(workers, scheduler)
    t1 = time.monotonic()
    try:
        n_workers = len(client.scheduler_info().get("workers", {}))
        progress.workers = n_workers
        futs = [client.submit(run_member, m, run, key=f"torsion-campaign-{tag}-m{m.index}", pure=False,
                              retries=0) for m in members]
        by_key = {f.key: m for f, m in zip(futs, members)}
        for fut in as_completed(futs):
            m = by_key[fut.key]
            try:
                row = fut.result()
            except Exception as err:     # a worker died under the member (KilledWorker) and the like
                row = failed_row(m, run, f"error: {type(err).__name__}: {' '.join(str(err).split())}")
            fut.release()
            on_row(row)
            progress.update(bool(row.get("stable")), m.law, row.get("compute_s"))
        return {"workers": n_workers, "startup_s": t1 - t0, "compute_wall_s": time.monotonic() - t1}
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def failed_row(m: Member, run: int, reason: str) -> dict[str, Any]:
    from torsion.campaign.columns import FIGURES
    from torsion.laws.config import LAW_KEYS
    row = {"member": m.index, "law": m.law, "law_kind": m.law_kind, "dt_s": m.dt_s, **m.plant,
           **{k: d for k, (d, _) in LAW_KEYS[m.law_kind].items()}, **m.gains}
    row.update(dict.fromkeys(FIGURES))
    row.update(stable=None, reason=reason, method=None, command_unit=None, compute_s=None, worker=None, run=run)
    return row
