"""The action of ``tamp serve`` (:mod:`tamp.tools.commands.serve`): check the options, then run
the planning service (FastAPI under uvicorn, warm worker processes) until Ctrl-C."""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import socket
import sys

import uvicorn

from lowlevel.errors import InputError
from tamp.tools.commands.serve import TOKEN_ENV
from tamp.tools.serve.app import create_app
from tamp.tools.serve.errors import ServiceError
from tamp.tools.serve.guard import LOOPBACK_NAMES, is_loopback, protocol_class
from tamp.tools.serve.limits import Limits
from tamp.tools.serve.published import Published
from tamp.tools.serve.settings import DEFAULT_MAX_BODY, ServeSettings
from tamp.tools.serve.worker import WorkerSettings

__all__ = ["run", "serve"]


def _positive(option: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{option} must be a positive number, got {value}")


def run(args: argparse.Namespace) -> int:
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
    names = [*LOOPBACK_NAMES, host.strip("[]"), *extra]
    if host in ("0.0.0.0", "::"):
        names += [socket.gethostname(), socket.getfqdn()]
    return tuple(dict.fromkeys(n.lower() for n in names if n))


def serve(settings: ServeSettings, host: str, port: int) -> None:
    """Run the service until Ctrl-C; print its URL on stdout once every worker is ready."""
    try:  # bind first: a port in use is an input error, before any worker starts
        sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
    except OSError as exc:
        raise InputError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    bound = sock.getsockname()[1]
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
        raise ServiceError(
            "the planning service did not start: its worker processes could not be started "
            "(see the messages above)"
        )
