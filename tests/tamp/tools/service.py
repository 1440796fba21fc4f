"""A ``tamp serve`` process for the service tests: started on a free port, waited for until
its health answer says it is ready, stopped (then killed) when the test module is done."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[3]
#: Seconds a service may take to start (its workers warm up first).
START_S = 240.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _answers(response: httpx.Response) -> bool:
    return response.status_code == 200


@contextmanager
def running_service(
    options: Sequence[str],
    log: Path,
    *,
    env: dict[str, str] | None = None,
    unset: Sequence[str] = (),
    cwd: Path | str = ROOT,
    ready: Callable[[httpx.Response], bool] = _answers,
) -> Iterator[tuple[str, subprocess.Popen]]:
    """``(url, process)`` of ``tamp serve --port PORT OPTIONS``, its output in ``log``;
    ``env`` adds to this process's environment and ``unset`` removes from it; ``ready``
    judges ``GET /health``."""
    port = free_port()
    argv = [sys.executable, "-m", "tamp", "serve", "--port", str(port), *options]
    environment = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *sys.path])}
    environment.update(env or {})
    for name in unset:
        environment.pop(name, None)
    with open(log, "wb") as out:
        process = subprocess.Popen(
            argv, stdout=out, stderr=subprocess.STDOUT, env=environment, cwd=cwd
        )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + START_S
    try:
        while True:
            assert process.poll() is None, f"tamp serve exited: {log.read_text()[-2000:]}"
            try:
                if ready(httpx.get(f"{url}/health", timeout=5)):
                    break
            except httpx.HTTPError:
                pass
            assert time.monotonic() < deadline, f"tamp serve did not start: {log.read_text()}"
            time.sleep(0.2)
        yield url, process
    finally:
        process.terminate()
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
