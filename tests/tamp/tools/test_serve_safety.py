"""The planning service probed as an attacker on the same machine would (issue: "a planning
service that is safe to run"): every path field, ``package://`` traversal, symlinks, the
existence oracle, server paths in answers, cross-site requests, the Host header, tokens, other
clients' jobs, leftovers, slow connections and every limit; then a bounded load test.

One service for the module: one worker (two for the load test would need more CPU than CI
has), two tokens, a data root of the test's own, small limits, short connection timeouts, and
its temporary folders under a folder of the test's (``TMPDIR``) so that leftovers can be seen.
All traffic goes to 127.0.0.1.
"""

from __future__ import annotations

import base64
import json
import socket
import struct
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from lowlevel.errors import InputError
from tamp.core.plan_io import read_plan
from tamp.formats.paths import example_robot_data_share
from tamp.tools.bench.serve import load_test
from tamp.tools.cli import main
from tamp.tools.client import Client
from tests.tamp.tools.service import START_S, free_port, running_service

ROOT = Path(__file__).resolve().parents[3]
DOMAINS = ROOT / "domains"
TOKEN_A = "token-a-0123456789abcdef"
TOKEN_B = "token-b-0123456789abcdef"
MAX_FILE = 1024 * 1024
MAX_UPLOAD = 1536 * 1024
MAX_PDDL = 64 * 1024
MAX_FACES = 5000
MAX_OBJECTS = 8
WORKER_MIB = 4096
HEADER_S = 2.0
BODY_S = 3.0
MAX_CONNECTIONS = 16
#: A mesh of the shipped robot, named by its package URL.
LINK0 = "package://example-robot-data/robots/panda_description/meshes/collision/link0.stl"
#: What a refused path's message says (it never names the file).
REFUSED = "not a file this service may read"


def _binary_stl(n_faces: int) -> bytes:
    """A binary STL of ``n_faces`` (degenerate) triangles."""
    record = struct.pack("<12fH", *([0.0] * 12), 0)
    return b"\0" * 80 + struct.pack("<I", n_faces) + record * n_faces


def _catalogue_stl(name: str) -> bytes:
    """The catalogue object ``name`` as a binary STL."""
    from midlevel.objects import load_object

    return load_object(name).mesh.export(file_type="stl")


@pytest.fixture(scope="module")
def data_root(tmp_path_factory) -> Path:
    """The service's --data-root: a task, symlinks in and out, an oversized PDDL file and a
    mesh of too many faces."""
    root = tmp_path_factory.mktemp("data-root")
    task = root / "tasks" / "packing"
    task.mkdir(parents=True)
    for f in ("domain.pddl", "problem.pddl", "scene.toml"):
        (task / f).write_text((DOMAINS / "packing" / f).read_text())
    (root / "escape").symlink_to("/etc")
    (root / "inside").symlink_to(root / "tasks")
    (root / "big.pddl").write_bytes(b";" * (MAX_FILE + 1))
    (root / "long.pddl").write_bytes(b";" * (MAX_PDDL + 1))
    (root / "many.stl").write_bytes(_binary_stl(MAX_FACES + 1))
    return root


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    """The service's TMPDIR (its workers' request folders go under it)."""
    return tmp_path_factory.mktemp("serve-tmp")


@pytest.fixture(scope="module")
def service(_test_cache_folder, tmp_path_factory, data_root, scratch):
    """``(url, process)`` of the running service; stopped after the module."""
    log = tmp_path_factory.mktemp("serve-safety") / "serve.log"
    options = ["--workers", "1", "--timeout", "600", "--cache-dir", str(_test_cache_folder),
               "--allow-test-faults", "--token", TOKEN_A, "--token", TOKEN_B,
               "--data-root", str(data_root), "--max-file-bytes", str(MAX_FILE),
               "--max-upload-bytes", str(MAX_UPLOAD), "--max-pddl-bytes", str(MAX_PDDL),
               "--max-mesh-faces", str(MAX_FACES), "--max-objects", str(MAX_OBJECTS),
               "--worker-memory", str(WORKER_MIB), "--header-timeout", str(HEADER_S),
               "--body-timeout", str(BODY_S), "--max-connections", str(MAX_CONNECTIONS)]  # fmt: skip
    env = {"TMPDIR": str(scratch)}

    def ready(r) -> bool:
        return r.status_code == 200 and r.json()["workers"]["idle"] >= 1

    with running_service(
        options, log, env=env, unset=["TAMP_SERVE_TOKEN"], cwd="/", ready=ready
    ) as (url, process):
        yield url, process


@pytest.fixture(scope="module")
def url(service) -> str:
    return service[0]


@pytest.fixture(scope="module")
def http(url):
    """An HTTP client with token A."""
    with httpx.Client(
        base_url=url, timeout=120, headers={"authorization": f"Bearer {TOKEN_A}"}
    ) as c:
        yield c


@pytest.fixture(scope="module")
def client(url):
    with Client(url, token=TOKEN_A) as c:
        yield c


def _error(response: httpx.Response) -> str:
    """The message of an error answer, checked to name no server path."""
    body = response.json()
    assert set(body) == {"error"}, body
    message = body["error"]["message"]
    share = example_robot_data_share()
    for server_path in (str(ROOT), "/etc/", "/proc/", "site-packages", str(share), "/tmp/"):
        assert server_path not in message, message
    return message


def _texts(task: str = "packing") -> dict[str, str]:
    return {f.split(".")[0]: (DOMAINS / task / f).read_text() for f in
            ("domain.pddl", "problem.pddl", "scene.toml")}  # fmt: skip


def _inline(scene: str, **extra) -> dict:
    t = _texts()
    return {"domain": t["domain"], "problem": t["problem"], "scene": scene, "motion": False,
            **extra}  # fmt: skip


def _scene_with(old: str, new: str) -> str:
    scene = _texts()["scene"]
    assert scene.count(old) == 1
    return scene.replace(old, new)


def _wait_idle(client: Client, limit_s: float = START_S) -> None:
    deadline = time.monotonic() + limit_s
    while True:
        counts = client.health().workers
        if counts.alive >= 1 and counts.idle >= 1:
            return
        assert time.monotonic() < deadline, f"no idle worker: {counts}"
        time.sleep(0.2)


# --- files: only published ones, named by field ----------------------------------------------
_Z = 'mesh = "puzzle_z"'
PATH_PROBES = {
    "paths.domain": (
        "/solve",
        {"paths": {"domain": "/etc/shadow", "problem": "/etc/hostname", "scene": "/etc/passwd"}},
    ),  # fmt: skip
    "paths.scene": (
        "/solve",
        {
            "paths": {
                "domain": str(DOMAINS / "packing" / "domain.pddl"),
                "problem": str(DOMAINS / "packing" / "problem.pddl"),
                "scene": "/proc/self/environ",
            }
        },
    ),  # fmt: skip
    "task": ("/solve", {"task": "../../../../../etc"}),
    "scene_path": ("/reorient", {"scene_path": "/etc/shadow", "object": "x"}),
    "base_dir": ("/validate", {"plan": {}, "base_dir": "/etc"}),
    "objects.item_3.mesh": ("/solve", _inline(_scene_with(_Z, 'mesh = "/etc/shadow.stl"'))),
    "robot.urdf": (
        "/solve",
        _inline(_texts()["scene"].replace("[robot]", '[robot]\nurdf = "/etc/hostname"', 1)),
    ),
    "plan.robot.urdf": ("/validate", {"plan": {"robot": {"urdf": "/etc/hostname"}}}),
}


@pytest.mark.slow
@pytest.mark.parametrize("field", sorted(PATH_PROBES))
def test_a_path_outside_the_published_files_is_403_naming_the_field(http, field):
    endpoint, body = PATH_PROBES[field]
    r = http.post(endpoint, json=body)
    assert r.status_code == 403, r.text
    message = _error(r)
    assert f"{field}: {REFUSED}" in message


@pytest.mark.slow
def test_whether_a_file_exists_outside_the_roots_is_not_told(http):
    answers = [
        http.post("/reorient", json={"scene_path": path, "object": "x"})
        for path in ("/etc/hostname", "/etc/no-such-file-here", "/no-such-folder/x.toml")
    ]
    assert {r.status_code for r in answers} == {403}
    assert len({r.text for r in answers}) == 1


@pytest.mark.slow
def test_symlinks_are_followed_before_the_check(http, data_root):
    r = http.post("/solve", json={"task": str(data_root / "escape")})  # -> /etc
    assert r.status_code == 403 and REFUSED in _error(r)
    r = http.post("/solve", json={"task": "escape/../../etc"})
    assert r.status_code == 403
    # a symlink that stays inside the root, and a path relative to the root, are followed
    answer = http.post("/solve", json={"task": "inside/packing", "motion": False})
    assert answer.status_code == 200 and answer.json()["status"] == "solved"
    missing = http.post("/solve", json={"task": "tasks/nothing"})
    assert missing.status_code == 404
    assert _error(missing) == "request: task: task folder 'tasks/nothing' not found"


@pytest.mark.slow
def test_package_url_traversal_is_refused(http):
    scene = _scene_with(_Z, 'mesh = "package://example-robot-data/../../../../etc/passwd.stl"')
    r = http.post("/solve", json=_inline(scene))
    assert r.status_code == 403
    assert "objects.item_3.mesh: the package URL leaves the example-robot-data" in _error(r)
    r = http.post("/reorient", json={"scene_path": "package://example-robot-data/../../x.toml",
                                     "object": "x"})  # fmt: skip
    assert r.status_code == 403 and "scene_path" in _error(r)


@pytest.mark.slow
def test_a_package_url_mesh_is_read(http):
    """The shipped robot's base link as an obstacle far from the work: the task is solved, and
    the plan's obstacle has that mesh's geometry."""
    import trimesh

    from tamp.formats.paths import resolve_package_url

    scene = _texts()["scene"] + (
        f'\n[[obstacles]]\nname = "link0"\nmesh = "{LINK0}"\npose = {{ xyz = [3.0, 3.0, 0.0] }}\n'
    )
    r = http.post("/solve", json=_inline(scene))
    assert r.status_code == 200, r.text
    answer = r.json()
    assert answer["status"] == "solved"
    (obstacle,) = [o for o in answer["plan"]["world"]["obstacles"] if o["name"] == "link0"]
    mesh = trimesh.load(resolve_package_url(LINK0), force="mesh")
    extent = np.ptp(np.asarray(obstacle["geometry"]["vertices"]), axis=0)
    assert extent == pytest.approx(mesh.extents, rel=1e-3)


@pytest.mark.slow
def test_uploaded_meshes_replace_server_paths(client, tmp_path):
    """A task whose scene names a mesh file by a relative path: the client uploads it, the
    plan's object has its geometry."""
    task = tmp_path / "uploaded"
    (task / "parts").mkdir(parents=True)
    t = _texts()
    (task / "domain.pddl").write_text(t["domain"])
    (task / "problem.pddl").write_text(t["problem"])
    (task / "scene.toml").write_text(_scene_with(_Z, 'mesh = "parts/z.stl"'))
    stl = _catalogue_stl("puzzle_z")
    (task / "parts" / "z.stl").write_bytes(stl)
    answer = client.solve(task, motion=False)
    assert answer.status == "solved"
    from midlevel.catalogue import CATALOGUE

    vertices = np.asarray(answer.plan["objects"]["item_3"]["geometry"]["vertices"])
    assert np.ptp(vertices, axis=0) == pytest.approx(CATALOGUE["puzzle_z"].extents, rel=1e-3)
    assert "tmp" not in json.dumps(answer.summary)  # the request's folder is not shown


@pytest.mark.slow
def test_an_upload_with_a_path_name_is_refused(http):
    data = base64.b64encode(_catalogue_stl("puzzle_z")).decode()
    for name in ("../z.stl", "/tmp/z.stl", "a/./z.stl", "z.txt"):
        body = _inline(_scene_with(_Z, f'mesh = "{name}"'),
                       files={name: {"format": "stl", "data": data}})  # fmt: skip
        r = http.post("/solve", json=body)
        assert r.status_code == 422, name
        assert "files" in r.json()["error"]["message"]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["..", "."])
def test_task_names_of_dots_are_refused(http, name):
    r = http.post("/solve", json=_inline(_texts()["scene"], name=name))
    assert r.status_code == 422
    assert _error(r) == f"request: name: '{name}' is not a name"


@pytest.mark.slow
def test_violations_name_package_urls_not_the_install_folder(http, shipped):
    """A validator's violation about the robot file names it by its package URL (the
    validator itself names the file it read, in the install folder)."""
    plan = read_plan(shipped("packing"))
    srdf = "package://example-robot-data/robots/panda_description/srdf/panda.srdf"
    plan["robot"]["urdf"] = srdf
    r = http.post("/validate", json={"plan": plan})
    assert r.status_code == 200 and r.json()["valid"] is False
    (violation,) = r.json()["report"]["violations"]
    assert violation["kind"] == "format" and srdf in violation["detail"]
    assert "site-packages" not in r.text and str(example_robot_data_share()) not in r.text


# --- cross-site requests, hosts, tokens ------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize(
    "content_type", ["text/plain", "application/x-www-form-urlencoded", "multipart/form-data"]
)
def test_a_body_that_is_not_json_is_415(http, content_type):
    r = http.post("/solve", content=b'{"task": "domains/packing"}',
                  headers={"content-type": content_type})  # fmt: skip
    assert r.status_code == 415 and "application/json" in _error(r)


@pytest.mark.slow
def test_no_cors_headers_without_an_allowed_origin(http):
    r = http.options("/solve", headers={"origin": "http://evil.example",
                                        "access-control-request-method": "POST"})  # fmt: skip
    assert "access-control-allow-origin" not in r.headers
    r = http.get("/objects", headers={"origin": "http://evil.example"})
    assert r.status_code == 200 and "access-control-allow-origin" not in r.headers


def test_cors_answers_the_given_origins_only():
    """With --cors-origin, a browser's preflight from that origin is allowed (and no other)."""
    import asyncio

    from tamp.tools.serve import ServeSettings
    from tamp.tools.serve.app import create_app

    settings = ServeSettings(cors_origins=("http://cell.example",), tokens=(TOKEN_A,))
    app = create_app(settings)  # called without its lifespan: no workers are started
    ask = {"access-control-request-method": "POST",
           "access-control-request-headers": "authorization,content-type"}  # fmt: skip

    async def calls() -> list[httpx.Response]:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://127.0.0.1") as web:
            return [
                await web.options("/solve", headers={"origin": "http://cell.example", **ask}),
                await web.options("/solve", headers={"origin": "http://evil.example", **ask}),
                await web.get("/objects"),
            ]

    allowed, other, unauthenticated = asyncio.run(calls())
    assert allowed.status_code == 200
    assert allowed.headers["access-control-allow-origin"] == "http://cell.example"
    assert other.status_code == 400 and "access-control-allow-origin" not in other.headers
    assert unauthenticated.status_code == 401  # the token is still needed


@pytest.mark.slow
def test_the_host_header_must_name_the_service(url):
    port = httpx.URL(url).port
    for host in ("evil.example", f"evil.example:{port}", f"rebind.localhost.evil:{port}"):
        r = httpx.get(f"{url}/health", headers={"host": host})
        assert r.status_code == 421, host
        assert "Host" in _error(r)
    for host in (f"localhost:{port}", f"127.0.0.1:{port}"):
        assert httpx.get(f"{url}/health", headers={"host": host}).status_code == 200


@pytest.mark.slow
def test_every_request_but_health_needs_a_token(url):
    health = httpx.get(f"{url}/health")
    assert health.status_code == 200 and health.json()["auth"] is True
    for method, path in (("GET", "/objects"), ("GET", "/jobs"), ("DELETE", "/jobs/x"),
                         ("POST", "/solve"), ("POST", "/debug/sleep")):  # fmt: skip
        for headers in ({}, {"authorization": "Bearer wrong-token-0123456789"},
                        {"authorization": TOKEN_A}):  # fmt: skip
            r = httpx.request(method, f"{url}{path}", headers=headers, json={})
            assert r.status_code == 401, (method, path, headers)
            assert r.headers.get("www-authenticate") == "Bearer"
    with Client(url, token="wrong-token-0123456789") as c, pytest.raises(InputError, match="token"):
        c.objects()
    with Client(url, token=TOKEN_B) as c:
        assert c.objects().objects


def test_serving_beyond_loopback_needs_a_token(monkeypatch, capsys):
    monkeypatch.delenv("TAMP_SERVE_TOKEN", raising=False)
    assert main(["serve", "--host", "0.0.0.0", "--port", str(free_port())]) == 2
    assert "is not loopback: give a token" in capsys.readouterr().err
    assert main(["serve", "--token", "short", "--port", str(free_port())]) == 2
    assert "at least 16 characters" in capsys.readouterr().err


# --- jobs belong to their client -------------------------------------------------------------
@pytest.mark.slow
def test_jobs_are_seen_and_cancelled_by_their_owner_only(url, client):
    _wait_idle(client)
    answers: list[httpx.Response] = []

    def sleeper() -> None:
        answers.append(
            httpx.post(
                f"{url}/debug/sleep",
                json={"seconds": 60, "job_id": "mine"},
                headers={"authorization": f"Bearer {TOKEN_A}"},
                timeout=90,
            )
        )

    thread = threading.Thread(target=sleeper)
    thread.start()
    deadline = time.monotonic() + 30
    while "mine" not in client.jobs().jobs:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    with Client(url, token=TOKEN_B) as other:
        assert other.jobs().jobs == []
        with pytest.raises(InputError, match="no queued or running job 'mine'"):
            other.cancel("mine")
        health = other.health()
        assert health.running == 1 and "mine" not in json.dumps(health.model_dump())
    assert client.cancel("mine").cancelled
    thread.join()
    assert answers[0].status_code == 409
    _wait_idle(client)


@pytest.mark.slow
def test_job_ids_are_unguessable(http):
    ids = [http.post("/debug/sleep", json={"seconds": 0}).json()["job_id"] for _ in range(2)]
    assert ids[0] != ids[1]
    assert all(len(i) == 32 and int(i, 16) >= 0 for i in ids)  # 128 random bits, hex


# --- leftovers and slow connections ----------------------------------------------------------
def _request_folders(scratch: Path) -> list[Path]:
    return sorted(scratch.glob("tamp-serve-*/worker-*/job-*"))


@pytest.mark.slow
def test_killed_workers_leave_no_request_folders(url, http, client, scratch):
    _wait_idle(client)
    restarts = client.health().workers.restarts
    for _ in range(2):
        r = http.post("/debug/crash", json={"exit_code": 9})
        assert r.status_code == 500
        _wait_idle(client)
    # a worker deaf to its time limit (in native code) is killed once the grace is over
    r = http.post("/debug/sleep", json={"seconds": 60, "time_limit_s": 1, "native": True})
    assert r.status_code == 504 and "stopped and replaced" in _error(r)
    _wait_idle(client)
    assert _request_folders(scratch) == []
    workers = sorted(scratch.glob("tamp-serve-*/worker-*"))
    health = client.health()
    assert len(workers) == health.workers.alive == 1
    assert health.workers.restarts == restarts + 3


@pytest.mark.slow
def test_half_sent_headers_are_cut_off(url):
    port = httpx.URL(url).port
    with socket.create_connection(("127.0.0.1", port)) as s:
        s.sendall(b"POST /solve HTTP/1.1\r\nHost: 127.0.0.1\r\n")  # never finished
        s.settimeout(HEADER_S + 20)
        assert s.recv(100) == b""  # closed by the service, not by the timeout here


@pytest.mark.slow
def test_a_body_sent_too_slowly_is_408(url):
    port = httpx.URL(url).port
    head = (f"POST /solve HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {TOKEN_A}\r\n"
            "Content-Type: application/json\r\nContent-Length: 100\r\n\r\n{")  # fmt: skip
    with socket.create_connection(("127.0.0.1", port)) as s:
        s.sendall(head.encode())
        s.settimeout(BODY_S + 20)
        answer = b""
        while b"}}" not in answer:
            chunk = s.recv(4096)
            if not chunk:
                break
            answer += chunk
    assert answer.startswith(b"HTTP/1.1 408")
    assert b"request body not received within" in answer


@pytest.mark.slow
def test_connections_beyond_the_cap_are_503(url):
    port = httpx.URL(url).port
    idle = [socket.create_connection(("127.0.0.1", port)) for _ in range(MAX_CONNECTIONS)]
    try:
        time.sleep(0.2)  # every one accepted
        r = httpx.get(f"{url}/health", timeout=10)
        assert r.status_code == 503
    finally:
        for s in idle:
            s.close()
    deadline = time.monotonic() + 30
    while httpx.get(f"{url}/health", timeout=10).status_code != 200:
        assert time.monotonic() < deadline
        time.sleep(0.1)


# --- limits ----------------------------------------------------------------------------------
@pytest.mark.slow
def test_limits_are_in_health(client):
    limits = client.health().limits
    assert (limits.max_file_bytes, limits.max_mesh_faces, limits.max_objects) == (
        MAX_FILE, MAX_FACES, MAX_OBJECTS
    )  # fmt: skip
    assert limits.worker_memory_mib == WORKER_MIB


@pytest.mark.slow
def test_the_workers_address_space_is_capped(service):
    _, process = service
    tasks = Path(f"/proc/{process.pid}/task").iterdir()  # workers start from any thread
    children = [pid for t in tasks for pid in (t / "children").read_text().split()]
    caps = []
    for pid in children:
        for line in Path(f"/proc/{pid}/limits").read_text().splitlines():
            if line.startswith("Max address space"):
                caps.append(line.split()[3])
    assert str(WORKER_MIB * 1024 * 1024) in caps


@pytest.mark.slow
def test_a_request_beyond_the_memory_cap_is_413_and_its_worker_replaced(http, client):
    _wait_idle(client)
    restarts = client.health().workers.restarts
    r = http.post("/debug/crash", json={"allocate_mib": 2 * WORKER_MIB})
    assert r.status_code == 413
    assert _error(r) == f"the request needs more memory than a worker may use ({WORKER_MIB} MiB)"
    deadline = time.monotonic() + START_S
    while client.health().workers.restarts == restarts:
        assert time.monotonic() < deadline
        time.sleep(0.1)
    _wait_idle(client)


@pytest.mark.slow
def test_a_pddl_text_beyond_the_limit_is_413(http, data_root):
    t = _texts()
    body = _inline(t["scene"])
    body["domain"] = t["domain"] + ";" * MAX_PDDL
    r = http.post("/solve", json=body)
    assert r.status_code == 413 and "request: domain: a PDDL text larger than" in _error(r)
    paths = {"domain": str(data_root / "long.pddl"),
             "problem": str(DOMAINS / "packing" / "problem.pddl"),
             "scene": str(DOMAINS / "packing" / "scene.toml")}  # fmt: skip
    r = http.post("/solve", json={"paths": paths})
    assert r.status_code == 413 and "paths.domain" in _error(r)


@pytest.mark.slow
def test_a_file_beyond_the_limit_is_413(http, data_root):
    paths = {"domain": "big.pddl", "problem": str(DOMAINS / "packing" / "problem.pddl"),
             "scene": str(DOMAINS / "packing" / "scene.toml")}  # fmt: skip
    r = http.post("/solve", json={"paths": paths})
    assert r.status_code == 413
    assert (
        _error(r)
        == f"request: paths.domain: larger than the service's file limit of {MAX_FILE} bytes"
    )


@pytest.mark.slow
def test_a_mesh_of_too_many_faces_is_422(http, data_root):
    scene = _scene_with(_Z, f'mesh = "{data_root / "many.stl"}"')
    r = http.post("/solve", json=_inline(scene))
    assert r.status_code == 422
    assert f"objects.item_3.mesh: a mesh of {MAX_FACES + 1} faces" in _error(r)
    data = base64.b64encode(_binary_stl(MAX_FACES + 1)).decode()
    body = _inline(_scene_with(_Z, 'mesh = "z.stl"'), files={"z.stl": {"format": "stl",
                                                                      "data": data}})  # fmt: skip
    r = http.post("/solve", json=body)
    assert r.status_code == 422 and f"files.z.stl: a mesh of {MAX_FACES + 1} faces" in _error(r)


@pytest.mark.slow
def test_uploads_beyond_the_limit_are_413(http):
    one = base64.b64encode(b"\0" * (MAX_UPLOAD // 2 + 1)).decode()  # each within the file limit
    files = {"a.stl": {"format": "stl", "data": one}, "b.stl": {"format": "stl", "data": one}}
    r = http.post("/solve", json=_inline(_texts()["scene"], files=files))
    assert r.status_code == 413 and "uploads exceed" in _error(r)


@pytest.mark.slow
def test_a_scene_of_too_many_objects_is_422(http):
    extra = "".join(
        f'\n[objects.extra_{i}]\nmesh = "puzzle_l"\nstart = {{ xyz = [0.4, 0.0, 0.1] }}\n'
        for i in range(MAX_OBJECTS)
    )
    r = http.post("/solve", json=_inline(_texts()["scene"] + extra))
    assert r.status_code == 422 and f"more than the service's limit of {MAX_OBJECTS}" in _error(r)


@pytest.mark.slow
def test_a_plan_of_too_many_faces_is_422(http, shipped):
    plan = read_plan(shipped("packing"))
    geometry = plan["objects"]["item_1"]["geometry"]
    geometry["faces"] = geometry["faces"] * (MAX_FACES // len(geometry["faces"]) + 1)
    r = http.post("/validate", json={"plan": plan})
    assert r.status_code == 422 and "plan.objects.item_1.geometry: a mesh of" in _error(r)


@pytest.mark.slow
def test_a_time_limit_below_the_floor_is_422_and_no_worker_is_replaced(http, client):
    _wait_idle(client)
    restarts = client.health().workers.restarts
    r = http.post("/solve", json={"task": "domains/packing", "time_limit_s": 1e-300})
    assert r.status_code == 422 and "below the service's floor of 1 s" in _error(r)
    assert client.health().workers.restarts == restarts


# --- load ------------------------------------------------------------------------------------
@pytest.mark.slow
def test_the_service_survives_a_bounded_load(url, client):
    """Six clients at once, two rounds each of a solve and five cheap requests: every answer
    has its documented status (200, 400, 403; 503 counted apart) and the service is well."""
    _wait_idle(client)
    row = load_test(url, [DOMAINS / "packing", DOMAINS / "tool"], clients=6, rounds=2,
                    timeout_s=300, token=TOKEN_A)  # fmt: skip
    print(
        f"\nload: {row['requests']} requests, {row['clients']} clients, {row['wall_s']:.1f} s: "
        f"p50 {row['p50_s']:.3f} s, p95 {row['p95_s']:.3f} s; solves p50 "
        f"{row['solve_p50_s']:.3f} s, p95 {row['solve_p95_s']:.3f} s; statuses "
        f"{row['statuses']}; errors {row['errors']}"
    )
    assert row["errors"] == 0, row.get("error")
    assert row["requests"] == 6 * 2 * 6
    assert row["statuses"].get("200", 0) >= 6 * 2 * 4  # every solve, health, objects, jobs
    health = client.health()
    assert health.status == "ok" and health.running == 0 and health.queued == 0
    with pytest.raises(InputError, match="loopback only"):
        load_test("http://192.0.2.1:8000", [DOMAINS / "packing"], clients=1, rounds=1)
