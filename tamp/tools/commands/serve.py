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

from tamp.tools.serve.limits import Limits

__all__ = ["register", "TOKEN_ENV", "DEFAULT_WORKER_MEMORY_MIB"]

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
    p.set_defaults(action="tamp.tools.commands.run.serve:run")


def _limit_options(p: argparse.ArgumentParser) -> None:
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
