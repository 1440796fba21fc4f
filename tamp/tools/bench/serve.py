"""The planning service's latency and throughput: ``tamp bench serve``.

Starts ``tamp serve`` (``--workers``, default 2, a fresh result cache; ``--no-memory``: its
workers keep nothing between requests but the result cache) on a free localhost port (or
uses the service at ``--url``, whose settings are its own), warms it (every task solved once per worker, so that caches and workers are warm), then:

* per task (default: the shipped packing, packing_order, assembly and tool), the warm latency
  of ``POST /solve`` (the task files sent inline, motion on) measured by the client, wall time
  of ``--repeats`` sequential requests: median and minimum, and the service's own
  ``timings`` split of the median request (symbolic, mid-level, motion, validation);
* the throughput with 1 and with 2 concurrent clients, each sending ``--repeats`` requests
  round-robin over the tasks: solves per minute over the wall time.

* with ``--load N``, a bounded load test (:func:`load_test`): N clients at once on 127.0.0.1,
  each sending ``--repeats`` rounds of a solve (motion off) and cheap requests (health,
  catalogue, jobs, a refused path, malformed JSON); every answer must carry its documented
  status; latency p50/p95 of all requests and of the solves, and the error count.

Rows: ``{"kind": "latency", "task", "median_s", "min_s", "repeats", "memory", "symbolic_s",
"midlevel_s", "motion_s", "validation_s", "total_s"}``, ``{"kind": "throughput",
"clients", "solves", "wall_s", "per_min", "memory"}`` and ``{"kind": "load", "clients",
"requests", "wall_s", "p50_s", "p95_s", "solve_p50_s", "solve_p95_s", "statuses",
"errors"}``. The target is a warm packing request within
:data:`TARGET_S`.
"""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

from lowlevel.errors import InputError
from tamp.core.pddl import DOMAINS_DIR
from tamp.tools.bench import progress, write_rows
from tamp.tools.client import Client, read_task_texts

__all__ = ["run", "load_test", "TARGET_S"]

#: Warm ``POST /solve`` latency target for the packing task, seconds.
TARGET_S = 0.5


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(
    workers: int, cache: Path, log: Path, memory: bool = True
) -> tuple[subprocess.Popen, str]:
    """Start ``tamp serve`` and wait until it answers; returns the process and its URL."""
    port = _free_port()
    argv = [sys.executable, "-m", "tamp", "serve", "--port", str(port), "--workers",
            str(workers), "--cache-dir", str(cache)]  # fmt: skip
    if not memory:
        argv.append("--no-memory")
    root = str(Path(__file__).resolve().parents[3])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, *sys.path])}
    with open(log, "wb") as out:
        process = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, env=env)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 300
    while True:
        if process.poll() is not None:
            raise RuntimeError(f"tamp serve exited: {log.read_text()[-2000:]}")
        try:
            if httpx.get(f"{url}/health", timeout=5).status_code == 200:
                return process, url
        except httpx.HTTPError:
            pass
        if time.monotonic() > deadline:
            process.kill()
            raise RuntimeError("tamp serve did not start within 300 s")
        time.sleep(0.2)


def _timed_solve(client, folder: Path, motion: bool):
    t0 = time.perf_counter()
    answer = client.solve(folder, motion=motion)
    return time.perf_counter() - t0, answer


def _throughput(url: str, folders: list[Path], clients: int, repeats: int, motion: bool) -> dict:
    errors: list[str] = []

    def one_client(offset: int) -> None:
        with Client(url) as client:
            for i in range(repeats):
                folder = folders[(offset + i) % len(folders)]
                try:
                    client.solve(folder, motion=motion)
                except Exception as exc:  # reported as a row error, the others go on
                    errors.append(f"{folder.name}: {exc}")

    t0 = time.perf_counter()
    threads = [threading.Thread(target=one_client, args=(c,)) for c in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    solves = clients * repeats - len(errors)
    row = {
        "kind": "throughput",
        "clients": clients,
        "solves": solves,
        "wall_s": round(wall, 3),
        "per_min": round(60.0 * solves / wall, 1),
    }
    if errors:
        row["error"] = errors[0]
    return row


def _percentile(values: list[float], q: float) -> float:
    """The ``q`` quantile (0..1) of ``values``, nearest rank."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q * (len(ordered) - 1))))]


def _load_requests(folder: Path, motion: bool) -> list[tuple[str, str, str, object, set[int]]]:
    """One round of a load-test client: ``(label, method, path, JSON body, statuses)``."""
    name, texts = read_task_texts(folder)
    solve = {**texts, "name": name, "motion": motion}
    return [
        ("solve", "POST", "/solve", solve, {200}),
        ("health", "GET", "/health", None, {200}),
        ("objects", "GET", "/objects", None, {200}),
        ("jobs", "GET", "/jobs", None, {200}),
        ("refused", "POST", "/solve", {"task": "/etc"}, {403}),
        ("malformed", "POST", "/solve", b'{"task": ', {400}),
    ]


def load_test(
    url: str,
    folders: list[Path],
    clients: int = 8,
    rounds: int = 2,
    motion: bool = False,
    timeout_s: float = 300.0,
    token: str | None = None,
) -> dict:
    """A bounded load test of the service at ``url`` (loopback only): ``clients`` threads
    at once, each ``rounds`` rounds of :func:`_load_requests` (its task from ``folders`` in
    turn); every request has ``timeout_s``. A request whose status is not the documented one
    (or that gets no answer) is an error; a 503 (the queue full, no free worker in time) is
    documented too and counted apart.

    Returns:
        the ``"load"`` row (module docstring).
    """
    host = httpx.URL(url).host
    if host not in ("127.0.0.1", "localhost", "::1"):
        raise InputError(f"the load test runs on loopback only, not {host}")
    rounds_of = [_load_requests(f, motion) for f in folders]
    latencies: list[tuple[str, float]] = []
    statuses: dict[str, int] = {}
    errors: list[str] = []
    lock = threading.Lock()
    headers = {"authorization": f"Bearer {token}"} if token else {}

    def one_client(c: int) -> None:
        with httpx.Client(base_url=url, timeout=timeout_s, headers=headers) as http:
            for r in range(rounds):
                for label, method, path, body, ok in rounds_of[(c + r) % len(rounds_of)]:
                    content = body if isinstance(body, bytes) else None
                    t0 = time.perf_counter()
                    try:
                        response = http.request(
                            method,
                            path,
                            json=None if content is not None else body,
                            content=content,
                            headers={"content-type": "application/json"},
                        )
                        status = response.status_code
                    except httpx.HTTPError as exc:
                        status, response = 0, None
                        with lock:
                            errors.append(f"{label}: {type(exc).__name__}")
                    seconds = time.perf_counter() - t0
                    with lock:
                        latencies.append((label, seconds))
                        statuses[str(status)] = statuses.get(str(status), 0) + 1
                        if status and response is not None and status not in ok and status != 503:
                            errors.append(f"{label}: HTTP {status}: {response.text[:120]}")

    t0 = time.perf_counter()
    threads = [threading.Thread(target=one_client, args=(c,)) for c in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    every = [s for _, s in latencies]
    solves = [s for label, s in latencies if label == "solve"]
    row = {
        "kind": "load",
        "clients": clients,
        "requests": len(latencies),
        "wall_s": round(wall, 3),
        "p50_s": round(_percentile(every, 0.5), 4),
        "p95_s": round(_percentile(every, 0.95), 4),
        "solve_p50_s": round(_percentile(solves, 0.5), 4),
        "solve_p95_s": round(_percentile(solves, 0.95), 4),
        "statuses": dict(sorted(statuses.items())),
        "errors": len(errors),
    }
    if errors:
        row["error"] = errors[0]
    return row


def run(args: argparse.Namespace) -> int:
    if args.repeats < 1:
        raise InputError(f"--repeats must be at least 1, got {args.repeats}")
    folders = [DOMAINS_DIR / name for name in args.tasks]
    motion = not args.no_motion
    tmp = Path(tempfile.mkdtemp(prefix="tamp-bench-serve-"))
    rows: list[dict] = []
    process = None
    try:
        if args.url:
            url = args.url.rstrip("/")
        else:
            progress(f"serve: starting tamp serve with {args.workers} worker(s)")
            t0 = time.perf_counter()
            process, url = _start(
                args.workers, tmp / "cache", tmp / "serve.log", memory=not args.no_memory
            )
            progress(f"serve: {url} ready in {time.perf_counter() - t0:.1f} s")
        with Client(url) as client:
            memory = client.health().memory
            for folder in folders:  # cold: fills the result cache
                seconds, answer = _timed_solve(client, folder, motion)
                progress(f"serve: cold {folder.name}: {answer.status} ({seconds:.2f} s)")
        # warm every worker on every task (two clients at once reach both workers)
        warm = _throughput(url, folders, args.workers, len(folders), motion)
        progress(f"serve: warm-up: {warm['solves']} solves ({warm['wall_s']:.1f} s)")
        with Client(url) as client:
            for folder in folders:
                samples = []
                for _ in range(args.repeats):
                    samples.append(_timed_solve(client, folder, motion))
                samples.sort(key=lambda s: s[0])
                median_s, median_answer = samples[len(samples) // 2]
                t = median_answer.summary.get("timings", {})
                row = {
                    "kind": "latency",
                    "task": folder.name,
                    "median_s": round(statistics.median(s for s, _ in samples), 4),
                    "min_s": round(samples[0][0], 4),
                    "repeats": args.repeats,
                    "memory": memory,
                }
                for key in ("symbolic_s", "midlevel_s", "motion_s", "validation_s", "total_s"):
                    row[key] = round(float(t.get(key, 0.0)), 4)
                rows.append(row)
                progress(f"serve: warm {folder.name}: median {row['median_s']:.3f} s")
        for clients in (1, 2):
            row = _throughput(url, folders, clients, args.repeats, motion)
            row["memory"] = memory
            rows.append(row)
            progress(f"serve: {clients} client(s): {row['per_min']:.1f} solves/min")
        if args.load > 0:
            row = load_test(url, folders, clients=args.load, rounds=args.repeats)
            rows.append(row)
            progress(f"serve: load, {args.load} clients: {row['errors']} error(s)")
    finally:
        if process is not None:
            process.terminate()
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
        shutil.rmtree(tmp, ignore_errors=True)
    _print(rows)
    write_rows(args.json, rows)
    return 0 if all("error" not in r for r in rows) else 1


def _print(rows: list[dict]) -> None:
    head = (
        f"{'task':<14} {'median':>7} {'min':>7} {'symb':>6} {'midlev':>7} {'motion':>7} "
        f"{'valid':>6} {'total':>6}"
    )
    print("warm POST /solve latency, seconds (client wall time; the service's split)")
    print(head)
    print("-" * len(head))
    for r in rows:
        if r["kind"] != "latency":
            continue
        print(
            f"{r['task']:<14} {r['median_s']:>7.3f} {r['min_s']:>7.3f} {r['symbolic_s']:>6.3f} "
            f"{r['midlevel_s']:>7.3f} {r['motion_s']:>7.3f} {r['validation_s']:>6.3f} "
            f"{r['total_s']:>6.3f}"
        )
    for r in rows:
        if r["kind"] == "throughput":
            extra = f" (error: {r['error']})" if "error" in r else ""
            print(
                f"throughput, {r['clients']} client(s): {r['per_min']:.1f} solves/min "
                f"({r['solves']} solves in {r['wall_s']:.1f} s){extra}"
            )
    for r in rows:
        if r["kind"] == "load":
            extra = f" (first error: {r['error']})" if "error" in r else ""
            print(
                f"load, {r['clients']} clients: {r['requests']} requests in {r['wall_s']:.1f} s, "
                f"p50 {r['p50_s']:.3f} s, p95 {r['p95_s']:.3f} s (solves p50 "
                f"{r['solve_p50_s']:.3f} s, p95 {r['solve_p95_s']:.3f} s), statuses "
                f"{r['statuses']}, {r['errors']} error(s){extra}"
            )
    for r in rows:
        if r["kind"] == "latency" and r["task"] == "packing":
            verdict = "met" if r["median_s"] <= TARGET_S else "missed"
            print(f"target: warm packing {r['median_s']:.3f} s <= {TARGET_S} s: {verdict}")
