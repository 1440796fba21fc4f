"""``tamp serve``: the planning service on localhost (see :mod:`tamp.tools.serve`).

Starts ``--workers`` warm worker processes (the tiers, unified-planning and the default robot
loaded once each), then answers ``POST /solve``, ``POST /reorient``, ``POST /validate``,
``GET /health``, ``GET /objects``, ``GET /jobs`` and ``DELETE /jobs/{id}`` on
``http://HOST:PORT`` until Ctrl-C. The URL is printed once every worker is ready.
``--allow-test-faults`` adds ``POST /debug/crash`` and ``POST /debug/sleep`` (for the
service's own tests; off by default, never for a production cell).

Safety (README "Running the service safely"): requests name published files only (the
shipped robots and domains, the catalogue and the ``--data-root`` folders); ``--token`` (or
:data:`TOKEN_ENV`) makes every request but ``GET /health`` carry a bearer token, and is
required to listen on anything but loopback; the limits on the work of a request (file,
upload and PDDL sizes, mesh faces, objects, the floor on a request's time limit, a worker's
memory) and on connections (header and body timeouts, connections at once) are options.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

from lowlevel.errors import InputError

__all__ = ["register", "run", "TOKEN_ENV", "DEFAULT_WORKER_MEMORY_MIB"]

#: The environment variable that gives the service's token (as ``--token`` does).
TOKEN_ENV = "TAMP_SERVE_TOKEN"
#: A worker's address-space cap by default, MiB (a warm worker maps about 0.6 GiB).
DEFAULT_WORKER_MEMORY_MIB = 4096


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
    p.add_argument(
        "--token", action="append", default=[], metavar="TOKEN",
        help=f"a bearer token every request but GET /health must carry (repeatable: one per "
        f"client; or ${TOKEN_ENV}); required unless --host is loopback",
    )  # fmt: skip
    p.add_argument(
        "--data-root", action="append", default=[], metavar="DIR",
        help="a folder whose files requests may name (repeatable; besides the shipped robots, "
        "domains and catalogue)",
    )  # fmt: skip
    p.add_argument(
        "--allowed-host", action="append", default=[], metavar="NAME",
        help="another name the Host header may give (besides the loopback names and --host)",
    )  # fmt: skip
    p.add_argument(
        "--cors-origin", action="append", default=[], metavar="ORIGIN",
        help="a web origin allowed to call the service from a browser (default: none)",
    )  # fmt: skip
    _limit_options(p)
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


def _limit_options(p: argparse.ArgumentParser) -> None:
    from tamp.tools.serve.limits import Limits

    d = Limits()
    for option, default, kind, text in (
        ("--max-file-bytes", d.max_file_bytes, int, "largest file a request names or uploads"),
        ("--max-upload-bytes", d.max_upload_bytes, int, "a request's uploads together"),
        ("--max-pddl-bytes", d.max_pddl_bytes, int, "largest PDDL domain or problem"),
        ("--max-mesh-faces", d.max_mesh_faces, int, "most faces of a mesh"),
        ("--max-objects", d.max_objects, int, "most objects and obstacles of a scene"),
        ("--min-time-limit", d.min_time_limit_s, float, "smallest time_limit_s, seconds"),
        ("--worker-memory", DEFAULT_WORKER_MEMORY_MIB, int,
         "a worker's address-space cap, MiB (0: no cap)"),
        ("--header-timeout", 10.0, float, "seconds to send a request's headers"),
        ("--body-timeout", 30.0, float, "seconds to send a request's body"),
        ("--max-connections", 256, int, "open connections at once"),
    ):  # fmt: skip
        p.add_argument(
            option, type=kind, default=default, metavar="N", help=f"{text} (default {default})"
        )


def _positive(option: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{option} must be a positive number, got {value}")


def run(args: argparse.Namespace) -> int:
    from tamp.tools.serve.guard import is_loopback
    from tamp.tools.serve.published import Published
    from tamp.tools.serve.settings import DEFAULT_MAX_BODY, ServeSettings
    from tamp.tools.serve.worker import WorkerSettings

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
    limits = _limits(args)
    if args.timeout < limits.min_time_limit_s:
        raise InputError(
            f"--timeout {args.timeout:g} is below --min-time-limit {limits.min_time_limit_s:g}"
        )
    tokens = _tokens(args)
    if not is_loopback(args.host) and not tokens:
        raise InputError(
            f"--host {args.host} is not loopback: give a token (--token or ${TOKEN_ENV}) so "
            "that only your clients may use the service"
        )
    published = Published.of(args.data_root)  # each must be a folder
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
            data_roots=tuple(str(r) for r in published.data_roots),
            memory_mib=args.worker_memory or None,
            limits=limits,
        ),
        tokens=tokens,
        allowed_hosts=_hosts(args.host, args.allowed_host),
        any_ip_host=args.host in ("0.0.0.0", "::"),
        cors_origins=tuple(args.cors_origin),
        header_timeout_s=args.header_timeout,
        body_timeout_s=args.body_timeout,
        max_connections=args.max_connections,
    )
    serve(settings, args.host, args.port)
    return 0


def _limits(args: argparse.Namespace):
    from tamp.tools.serve.limits import Limits

    for option, value in (
        ("--max-file-bytes", args.max_file_bytes),
        ("--max-upload-bytes", args.max_upload_bytes),
        ("--max-pddl-bytes", args.max_pddl_bytes),
        ("--max-mesh-faces", args.max_mesh_faces),
        ("--max-objects", args.max_objects),
        ("--max-connections", args.max_connections),
    ):
        if value < 1:
            raise InputError(f"{option} must be at least 1, got {value}")
    if args.worker_memory < 0:
        raise InputError(
            f"--worker-memory must be 0 (no cap) or more MiB, got {args.worker_memory}"
        )
    _positive("--min-time-limit", args.min_time_limit)
    _positive("--header-timeout", args.header_timeout)
    _positive("--body-timeout", args.body_timeout)
    return Limits(
        max_file_bytes=args.max_file_bytes,
        max_upload_bytes=args.max_upload_bytes,
        max_mesh_faces=args.max_mesh_faces,
        max_objects=args.max_objects,
        max_pddl_bytes=args.max_pddl_bytes,
        min_time_limit_s=args.min_time_limit,
    )


def _tokens(args: argparse.Namespace) -> tuple[str, ...]:
    tokens = list(args.token)
    env = os.environ.get(TOKEN_ENV, "")
    if env.strip():
        tokens.append(env.strip())
    for t in tokens:
        if len(t) < 16 or any(c.isspace() for c in t):
            raise InputError(
                "a token must have at least 16 characters and no spaces (e.g. "
                "python -c 'import secrets; print(secrets.token_urlsafe())')"
            )
    return tuple(dict.fromkeys(tokens))


def _hosts(host: str, extra: list[str]) -> tuple[str, ...]:
    """The names a Host header may give: loopback, the bound host, the machine's names."""
    import socket

    from tamp.tools.serve.guard import LOOPBACK_NAMES

    names = [*LOOPBACK_NAMES, host.strip("[]"), *extra]
    if host in ("0.0.0.0", "::"):
        names += [socket.gethostname(), socket.getfqdn()]
    return tuple(dict.fromkeys(n.lower() for n in names if n))


def serve(settings, host: str, port: int) -> None:
    """Run the service until Ctrl-C; print its URL on stdout once every worker is ready."""
    import asyncio
    import socket

    import uvicorn

    from tamp.tools.serve.app import create_app

    try:  # bind first: a port in use is an input error, before any worker starts
        sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
    except OSError as exc:
        raise InputError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    bound = sock.getsockname()[1]
    from tamp.tools.serve.guard import protocol_class

    config = uvicorn.Config(
        create_app(settings),
        log_level="warning",
        http=protocol_class(settings.header_timeout_s),
        limit_concurrency=settings.max_connections,
    )
    server = uvicorn.Server(config)

    async def main() -> None:
        serving = asyncio.ensure_future(server.serve(sockets=[sock]))
        while not server.started and not serving.done():
            await asyncio.sleep(0.05)
        if server.started:
            print(
                f"tamp serve: http://{host}:{bound} ({settings.workers} worker(s), time limit "
                f"{settings.time_limit_s:g} s, "
                f"{'token required' if settings.tokens else 'no token'}); Ctrl-C stops",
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
        from tamp.tools.serve.errors import ServiceError

        raise ServiceError(
            "the planning service did not start: its worker processes could not be started "
            "(see the messages above)"
        )
