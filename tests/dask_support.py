"""A real Dask cluster on loopback: one `dask scheduler` and N `dask worker` processes of this
environment, on free ports, each in its own session; they exit by themselves if left behind (the
scheduler after an idle minute, the workers when the scheduler is gone)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from roost import udp


def dask_cmd() -> list[str]:
    exe = Path(sys.executable).with_name("dask")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "distributed.cli.dask_scheduler"]


class LoopbackCluster:
    def __init__(self, workers: int, directory: Path):
        self.n = workers
        self.dir = Path(directory)
        self.port = udp.free_port(kind=1)
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.scheduler: subprocess.Popen | None = None
        self.workers: list[subprocess.Popen] = []

    def _spawn(self, args: list[str], name: str) -> subprocess.Popen:
        log = open(self.dir / f"{name}.log", "wb")
        return subprocess.Popen(dask_cmd() + args, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True, cwd=self.dir)

    def __enter__(self) -> "LoopbackCluster":
        self.dir.mkdir(parents=True, exist_ok=True)
        self.scheduler = self._spawn(["scheduler", "--host", "127.0.0.1", "--port", str(self.port),
                                      "--no-dashboard", "--idle-timeout", "60"], "scheduler")
        for i in range(self.n):
            # --no-nanny: the worker is this very process, so killing it kills the worker.
            self.workers.append(self._spawn(["worker", self.address, "--host", "127.0.0.1", "--nthreads", "1",
                                             "--no-nanny", "--no-dashboard", "--death-timeout", "20",
                                             "--preload", "harness.campaign",   # as docs/cluster.md's workers
                                             "--local-directory", str(self.dir / f"w{i}"),
                                             "--name", f"w{i}"], f"worker{i}"))
        self.wait_for_workers(self.n)
        return self

    def wait_for_workers(self, n: int, timeout: float = 60.0) -> None:
        from distributed import Client

        deadline = time.monotonic() + timeout
        with Client(self.address, timeout=timeout, set_as_default=False) as client:
            while len(client.scheduler_info(n_workers=-1)["workers"]) < n:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"{n} Dask workers did not join {self.address} in {timeout} s; "
                                       f"logs in {self.dir}")
                time.sleep(0.1)

    def kill_worker(self, i: int) -> None:
        os.killpg(self.workers[i].pid, signal.SIGKILL)
        self.workers[i].wait()

    def kill_busy_worker(self, i: int, timeout: float = 60.0) -> int:
        """SIGKILL worker i while the scheduler has a task running on it; returns how many it had."""
        from distributed import Client

        deadline = time.monotonic() + timeout
        with Client(self.address, timeout=timeout, set_as_default=False) as client:
            address = next(a for a, w in client.scheduler_info(n_workers=-1)["workers"].items()
                           if w.get("name") == f"w{i}")
            while not (busy := len(client.processing().get(address, ()))):
                if time.monotonic() > deadline:
                    raise TimeoutError(f"worker w{i} got no task in {timeout} s")
                time.sleep(0.02)
            self.kill_worker(i)
        return busy

    def __exit__(self, *exc) -> None:
        for p in [*self.workers, self.scheduler]:
            if p is not None and p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                p.wait()
