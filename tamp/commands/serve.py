"""``tamp serve``: the planning service on localhost (see :mod:`tamp.serve`).

Starts ``--workers`` warm worker processes (the tiers, unified-planning and the default robot
loaded once each), then answers ``POST /solve``, ``POST /reorient``, ``POST /validate``,
``GET /health``, ``GET /objects``, ``GET /jobs`` and ``DELETE /jobs/{id}`` on
``http://HOST:PORT`` until Ctrl-C. The URL is printed once every worker is ready.
``--allow-test-faults`` adds ``POST /debug/crash`` and ``POST /debug/sleep`` (for the
service's own tests; off by default, never for a production cell).
"""

from __future__ import annotations

import argparse
import math
import sys

from lowlevel.errors import InputError

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "serve",
        help="run the planning service (HTTP/JSON on localhost; warm worker processes)",
        description="Serve POST /solve, /reorient, /validate and GET /health, /objects over "
        "HTTP/JSON, with the planners kept warm in a bounded pool of worker processes.",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, metavar="N", help="port (default 8000)")
    p.add_argument(
        "--workers", type=int, default=2, metavar="N", help="worker processes (default 2)"
    )
    p.add_argument(
        "--timeout", type=float, default=300.0, metavar="S",
        help="seconds a request may run (default 300; a request may ask for less)",
    )  # fmt: skip
    p.add_argument(
        "--queue-timeout", type=float, default=60.0, metavar="S",
        help="seconds a request may wait for a free worker (default 60)",
    )  # fmt: skip
    p.add_argument(
        "--max-queue", type=int, default=64, metavar="N",
        help="requests that may wait at once (default 64)",
    )  # fmt: skip
    p.add_argument(
        "--max-body", type=int, default=None, metavar="BYTES",
        help="largest request body (default 32 MiB)",
    )  # fmt: skip
    p.add_argument("--cache-dir", metavar="DIR", help="result cache folder")
    p.add_argument("--no-cache", action="store_true", help="do not read or write the cache")
    p.add_argument(
        "--no-memory", action="store_true",
        help="workers keep no parsed problems, worlds or validation reports between requests",
    )  # fmt: skip
    p.add_argument(
        "--allow-test-faults", action="store_true",
        help="enable POST /debug/crash and /debug/sleep (the service's tests only; off by "
        "default)",
    )  # fmt: skip
    p.set_defaults(func=run)


def _positive(option: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{option} must be a positive number, got {value}")


def run(args: argparse.Namespace) -> int:
    from tamp.serve.settings import DEFAULT_MAX_BODY, ServeSettings
    from tamp.serve.worker import WorkerSettings

    if args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}")
    if not 0 <= args.port <= 65535:
        raise InputError(f"--port must be 0..65535, got {args.port}")
    _positive("--timeout", args.timeout)
    _positive("--queue-timeout", args.queue_timeout)
    if args.max_queue < 0:
        raise InputError(f"--max-queue must be 0 or more, got {args.max_queue}")
    max_body = DEFAULT_MAX_BODY if args.max_body is None else args.max_body
    if max_body < 1:
        raise InputError(f"--max-body must be at least 1 byte, got {max_body}")
    settings = ServeSettings(
        workers=args.workers,
        time_limit_s=args.timeout,
        queue_timeout_s=args.queue_timeout,
        max_queue=args.max_queue,
        max_body=max_body,
        worker=WorkerSettings(
            cache_dir=args.cache_dir,
            use_cache=not args.no_cache,
            memory=not args.no_memory,
            allow_test_faults=args.allow_test_faults,
        ),
    )
    serve(settings, args.host, args.port)
    return 0


def serve(settings, host: str, port: int) -> None:
    """Run the service until Ctrl-C; print its URL on stdout once every worker is ready."""
    import asyncio
    import socket

    import uvicorn

    from tamp.serve.app import create_app

    try:  # bind first: a port in use is an input error, before any worker starts
        sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
    except OSError as exc:
        raise InputError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    bound = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(create_app(settings), log_level="warning"))

    async def main() -> None:
        serving = asyncio.ensure_future(server.serve(sockets=[sock]))
        while not server.started and not serving.done():
            await asyncio.sleep(0.05)
        if server.started:
            print(
                f"tamp serve: http://{host}:{bound} ({settings.workers} worker(s), time limit "
                f"{settings.time_limit_s:g} s); Ctrl-C stops",
                flush=True,
            )
        await serving

    interrupted = False
    try:
        asyncio.run(main())
    except KeyboardInterrupt:
        interrupted = True
    finally:
        sock.close()
    sys.stdout.flush()
    if not server.started and not interrupted:
        from tamp.serve.errors import ServiceError

        raise ServiceError(
            "the planning service did not start: its worker processes could not be started "
            "(see the messages above)"
        )
