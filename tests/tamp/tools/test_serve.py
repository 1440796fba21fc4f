"""The planning service (``tamp serve``) started for real on a free localhost port, exercised
over HTTP with httpx and :class:`tamp.tools.client.Client`.

The service runs in a subprocess with two workers, test faults allowed, and the test run's
result cache (the one the ``shipped`` fixture's CLI runs use), so its plans can be compared
with the CLI's for the same inputs.
"""

from __future__ import annotations

import json
import socket
import threading
import time
from pathlib import Path

import httpx
import pytest

from lowlevel.errors import InputError, LowLevelError, MidLevelError, SymbolicError
from tamp.checks.validate import validate_plan
from tamp.core.plan_io import read_plan
from tamp.formats import parse_plan
from tamp.tools.cli import main
from tamp.tools.client import Client
from tamp.tools.serve import ServeSettings, ServiceError
from tamp.tools.serve.errors import ErrorAnswer, error_class
from tests.tamp.tools.service import START_S, free_port, running_service

ROOT = Path(__file__).resolve().parents[3]
DOMAINS = ROOT / "domains"
SCENES = ROOT / "examples" / "scenes"
#: Shipped tasks solved with motion through the service and compared with the CLI's plans.
TASKS = ("packing", "packing_order", "assembly", "tool")
MAX_BODY = 4 * 1024 * 1024
#: Seconds the service may take to start (two workers warming up on a busy machine).


def _without_timings(value):
    """``value`` without any ``timings`` entry (the only part of a plan that may differ)."""
    if isinstance(value, dict):
        return {k: _without_timings(v) for k, v in value.items() if k != "timings"}
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


def _same_plan(a: dict, b: dict) -> bool:
    return _without_timings(json.loads(json.dumps(a))) == _without_timings(
        json.loads(json.dumps(b))
    )


@pytest.fixture(scope="module")
def service(_test_cache_folder, tmp_path_factory):
    """The URL of a running service (2 workers, test faults on); stopped after the module."""
    log = tmp_path_factory.mktemp("serve") / "serve.log"
    options = ["--workers", "2", "--timeout", "600", "--max-body", str(MAX_BODY),
               "--cache-dir", str(_test_cache_folder), "--allow-test-faults"]  # fmt: skip
    with running_service(options, log) as (url, _process):
        yield url


@pytest.fixture(scope="module")
def client(service):
    with Client(service) as c:
        yield c


def _wait_workers(client: Client, alive: int = 2, limit_s: float = START_S) -> None:
    """Wait until ``alive`` workers are up and idle (after a replacement)."""
    deadline = time.monotonic() + limit_s
    while True:
        counts = client.health().workers
        if counts.alive >= alive and counts.idle >= alive:
            return
        assert time.monotonic() < deadline, f"workers not back: {counts}"
        time.sleep(0.2)


def _error(response: httpx.Response) -> dict:
    assert response.headers["content-type"].startswith("application/json")
    body = response.json()
    assert set(body) == {"error"} and set(body["error"]) == {"tier", "message"}
    assert "\n" not in body["error"]["message"]
    return body["error"]


# --- status endpoints ------------------------------------------------------------------------
@pytest.mark.slow
def test_health_reports_warm_workers_and_version(client):
    health = client.health()
    assert health.status == "ok"
    assert health.workers.size == 2 and health.workers.alive >= 1
    assert health.tamp_version and health.max_body == MAX_BODY and health.memory
    assert health.running == 0 and health.queued == 0 and not health.auth
    assert "jobs" not in health.model_dump()  # counts, never ids


@pytest.mark.slow
def test_objects_are_the_catalogue(client):
    from midlevel.catalogue import CATALOGUE

    listed = client.objects().objects
    assert [o.name for o in listed] == list(CATALOGUE)
    for o in listed:
        entry = CATALOGUE[o.name]
        assert o.description == entry.description
        assert o.extents == pytest.approx(entry.extents) and o.volume == pytest.approx(entry.volume)


@pytest.mark.slow
def test_unknown_endpoint_is_a_json_error(service):
    r = httpx.get(f"{service}/nothing")
    assert r.status_code == 404 and "no such endpoint" in _error(r)["message"]


def test_debug_endpoints_are_off_by_default():
    from tamp.tools.serve.app import create_app

    paths = {getattr(r, "path", "") for r in create_app(ServeSettings()).routes}
    assert "/solve" in paths and "/health" in paths
    assert not any(p.startswith("/debug") for p in paths)


# --- solving ---------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
def test_solve_shipped_task_gives_the_cli_plan(client, shipped, task):
    answer = client.solve(DOMAINS / task)  # the texts, sent inline
    assert answer.status == "solved" and answer.valid is True
    assert answer.summary["task"] == task and answer.summary["valid"] is True
    assert answer.text.startswith(f"{task}: solved in")
    parse_plan(answer.plan)  # the published plan format
    assert _same_plan(answer.plan, read_plan(shipped(task)))  # what `tamp solve` wrote
    assert validate_plan(answer.plan).ok  # the independent validator


@pytest.mark.slow
def test_repeated_solves_give_the_cli_plan(client, shipped):
    """Each worker keeps the problem, the world and the validation of a task it solved: the
    third request reaches a worker that has seen the task (two workers, taken in turn)."""
    reference = read_plan(shipped("assembly"))
    for _ in range(3):
        answer = client.solve(DOMAINS / "assembly", inline=False)
        assert answer.valid is True and _same_plan(answer.plan, reference)
        assert answer.summary["validation"].startswith("valid:")


@pytest.mark.slow
def test_solve_by_folder_on_the_server_and_unsolvable_report(client):
    from tamp.core.solve import solve_task

    answer = client.solve(DOMAINS / "packing_unsolvable", inline=False, motion=False)
    local = solve_task(DOMAINS / "packing_unsolvable", motion=False)
    assert answer.status == local.status == "unsolvable"
    assert answer.plan is None and answer.valid is None
    assert answer.text == local.report
    assert answer.summary["learned"] == local.summary()["learned"]


@pytest.mark.slow
def test_concurrent_solves_equal_sequential_ones(service, client):
    tasks = ("packing", "packing_order")
    sequential = {t: client.solve(DOMAINS / t, motion=False) for t in tasks}
    results: dict[str, object] = {}

    def solve(task: str) -> None:
        with Client(service) as own:
            results[task] = own.solve(DOMAINS / task, motion=False)

    threads = [threading.Thread(target=solve, args=(t,)) for t in tasks]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for t in tasks:
        assert results[t].status == "solved"
        assert _same_plan(results[t].plan, sequential[t].plan)
        assert results[t].job_id != sequential[t].job_id


@pytest.mark.slow
def test_cli_solve_with_server(service, shipped, tmp_path, capsys):
    reference = read_plan(shipped("packing"))
    out = tmp_path / "remote"
    assert main(["solve", str(DOMAINS / "packing"), "--server", service, "--out", str(out)]) == 0
    text = capsys.readouterr().out.splitlines()
    assert text[0].startswith("packing: solved in 1 round(s)")
    assert text[-2].startswith("validation: valid:") and text[-1] == f"wrote {out / 'plan.json'}"
    assert _same_plan(read_plan(out / "plan.json"), reference)
    assert main(["solve", str(DOMAINS / "packing"), "--server", service, "--json",
                 "--out", str(out), "--quiet"]) == 0  # fmt: skip
    summary = json.loads(capsys.readouterr().out)
    assert summary["status"] == "solved" and summary["plan_file"] == str(out / "plan.json")
    argv = ["solve", str(DOMAINS / "packing"), "--server", service, "--out", str(out), "--png"]
    assert main(argv) == 2
    assert "--png needs the local planners: drop --server" in capsys.readouterr().err


def test_cli_solve_with_unreachable_server(tmp_path, capsys):
    url = f"http://127.0.0.1:{free_port()}"
    argv = ["solve", str(DOMAINS / "packing"), "--server", url, "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err.splitlines()[-1]
    assert err.startswith("error (service): cannot reach the planning service at " + url)


# --- reorient and validate -------------------------------------------------------------------
@pytest.mark.slow
def test_reorient_gives_the_cli_plan(client, shipped):
    answer = client.reorient(SCENES / "puzzle_flip.toml", "puzzle_l")
    assert answer.summary["valid"] is True and answer.summary["regrasps"] >= 1
    assert answer.text.startswith("puzzle_l: ")
    assert _same_plan(answer.plan, read_plan(shipped("puzzle_flip")))


@pytest.mark.slow
def test_reorient_unknown_object_is_an_input_error(client):
    with pytest.raises(InputError, match="no object 'nothing'"):
        client.reorient(SCENES / "puzzle_flip.toml", "nothing")


@pytest.mark.slow
def test_validate_a_plan_and_a_corrupted_one(client, shipped):
    plan = read_plan(shipped("packing"))
    answer = client.validate(plan)
    assert answer.valid and answer.summary.startswith("valid:")
    bad = json.loads(json.dumps(plan))
    bad["objects"]["item_1"]["goal_pose"][0][3] += 0.05  # 5 cm off: the goal is missed
    answer = client.validate(bad)
    assert not answer.valid and answer.report["violations"]
    assert answer.summary.startswith("invalid:")


# --- bad input -------------------------------------------------------------------------------
@pytest.mark.slow
def test_malformed_json_is_400(service):
    r = httpx.post(
        f"{service}/solve", content=b'{"task": ', headers={"content-type": "application/json"}
    )
    assert r.status_code == 400
    error = _error(r)
    assert error["tier"] == "input" and error["message"].startswith("malformed JSON")


@pytest.mark.slow
def test_unknown_key_and_wrong_type_are_422(service):
    r = httpx.post(f"{service}/solve", json={"task": "domains/packing", "sede": 1})
    assert r.status_code == 422
    assert _error(r)["message"] == "request: sede: unknown key (did you mean 'seed'?)"
    r = httpx.post(f"{service}/solve", json={"task": "domains/packing", "seed": "one"})
    assert r.status_code == 422 and "seed" in _error(r)["message"]
    r = httpx.post(f"{service}/solve", json={"version": 2, "task": "domains/packing"})
    assert r.status_code == 422 and "version" in _error(r)["message"]
    r = httpx.post(f"{service}/solve", json={"domain": "(define)"})
    assert r.status_code == 422
    assert _error(r)["message"] == "request: an inline task also needs problem, scene"


@pytest.mark.slow
def test_oversized_body_is_413(service):
    r = httpx.post(
        f"{service}/validate",
        content=b" " * (MAX_BODY + 1024),
        headers={"content-type": "application/json"},
    )
    assert r.status_code == 413
    error = _error(r)
    assert error["tier"] == "input" and str(MAX_BODY) in error["message"]


@pytest.mark.slow
def test_missing_task_folder_is_404(client):
    with pytest.raises(InputError, match=f"task folder '{DOMAINS / 'missing'}' not found"):
        client.solve(DOMAINS / "missing", inline=False)  # as the client named it
    r = httpx.post(f"{client.url}/solve", json={"task": "domains/missing"})
    assert r.status_code == 404 and _error(r)["tier"] == "input"
    assert str(ROOT) not in _error(r)["message"]


@pytest.mark.slow
def test_unknown_catalogue_object_is_an_input_error(service, tmp_path):
    scene = (DOMAINS / "packing" / "scene.toml").read_text()
    assert scene.count('mesh = "puzzle_z"') == 1
    body = {
        "domain": (DOMAINS / "packing" / "domain.pddl").read_text(),
        "problem": (DOMAINS / "packing" / "problem.pddl").read_text(),
        "scene": scene.replace('mesh = "puzzle_z"', 'mesh = "puzzle_q"'),
        "motion": False,
    }
    r = httpx.post(f"{service}/solve", json=body, timeout=120)
    assert 400 <= r.status_code < 500
    error = _error(r)
    assert error["tier"] == "input" and "puzzle_q" in error["message"]
    assert "tamp-serve-" not in error["message"]  # the worker's folder is not shown


@pytest.mark.slow
def test_inline_scene_with_a_relative_mesh_file_is_refused(client):
    scene = (DOMAINS / "packing" / "scene.toml").read_text()
    with pytest.raises(InputError, match=r"objects\.item_3\.mesh: 'parts/z\.stl' is a relative"):
        client.solve(
            domain=(DOMAINS / "packing" / "domain.pddl").read_text(),
            problem=(DOMAINS / "packing" / "problem.pddl").read_text(),
            scene=scene.replace('mesh = "puzzle_z"', 'mesh = "parts/z.stl"'),
        )


@pytest.mark.slow
def test_pddl_error_is_a_symbolic_error(client):
    with pytest.raises(SymbolicError):
        client.solve(
            domain=(DOMAINS / "packing" / "domain.pddl").read_text(),
            problem="(define (problem p) (:domain packing) (:objects item_1 - item",
            scene=(DOMAINS / "packing" / "scene.toml").read_text(),
        )


def test_client_raises_the_tier_of_the_answer():
    assert error_class("input") is InputError and error_class("symbolic") is SymbolicError
    assert error_class("mid-level") is MidLevelError and error_class("low-level") is LowLevelError
    exc = ErrorAnswer(504, "service", "time limit exceeded").exception()
    assert isinstance(exc, ServiceError) and exc.status == 504 and exc.tier == "service"


def test_unreachable_service_is_a_service_error():
    url = f"http://127.0.0.1:{free_port()}"
    with Client(url, timeout=5) as c, pytest.raises(ServiceError, match=f"cannot reach .* {url}"):
        c.health()
    with pytest.raises(InputError, match="not a service URL: 'localhost:8000'"):
        Client("localhost:8000")


# --- limits, cancelling, crashes -------------------------------------------------------------
@pytest.mark.slow
def test_time_limit_exceeded_is_504_and_the_worker_goes_on(service, client):
    """The worker stops a request past its limit itself: no worker is replaced."""
    _wait_workers(client)
    restarts = client.health().workers.restarts
    r = httpx.post(f"{service}/debug/sleep", json={"seconds": 60, "time_limit_s": 1}, timeout=60)
    assert r.status_code == 504 and "time limit exceeded" in _error(r)["message"]
    answer = client.solve(DOMAINS / "packing", motion=False)
    assert answer.status == "solved" and answer.summary["task"] == "packing"
    health = client.health()
    assert health.workers.restarts == restarts and health.workers.alive == 2


@pytest.mark.slow
def test_time_limit_below_the_floor_is_422(client):
    with pytest.raises(InputError, match="time_limit_s: 1e-300 s is below the service's floor"):
        client.solve(DOMAINS / "packing", time_limit_s=1e-300)


@pytest.mark.slow
def test_crashed_worker_is_500_and_the_service_goes_on(service, client):
    _wait_workers(client)
    restarts = client.health().workers.restarts
    r = httpx.post(f"{service}/debug/crash", json={"exit_code": 7}, timeout=60)
    assert r.status_code == 500
    error = _error(r)
    assert error["tier"] == "service" and "died" in error["message"]
    assert "exit status 7" in error["message"]
    health = client.health()
    assert health.status == "ok" and health.workers.restarts == restarts + 1
    answer = client.solve(DOMAINS / "packing", motion=False)
    assert answer.status == "solved" and answer.summary["task"] == "packing"
    _wait_workers(client)


@pytest.mark.slow
def test_full_queue_is_503(service, client):
    _wait_workers(client)
    sleepers = [
        threading.Thread(
            target=httpx.post,
            args=(f"{service}/debug/sleep",),
            kwargs={"json": {"seconds": 3.0, "job_id": f"sleeper-{i}"}, "timeout": 60},
        )
        for i in range(2)
    ]
    for t in sleepers:
        t.start()
    deadline = time.monotonic() + 30
    while client.health().workers.busy < 2:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    r = httpx.post(f"{service}/debug/sleep", json={"seconds": 0, "queue_timeout_s": 0})
    for t in sleepers:
        t.join()
    assert r.status_code == 503
    assert "no free worker" in _error(r)["message"]
    _wait_workers(client)
    r = httpx.post(f"{service}/debug/sleep", json={"seconds": 0, "queue_timeout_s": 0})
    assert r.status_code == 200 and r.json()["slept"] == 0  # a free worker is taken at once


@pytest.mark.slow
def test_cancel_a_running_job(service, client):
    _wait_workers(client)
    answers: list[httpx.Response] = []
    job = threading.Thread(
        target=lambda: answers.append(
            httpx.post(
                f"{service}/debug/sleep", json={"seconds": 60, "job_id": "cancel-me"}, timeout=60
            )
        )
    )
    job.start()
    deadline = time.monotonic() + 30
    while "cancel-me" not in client.jobs().jobs:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    assert client.cancel("cancel-me").cancelled
    job.join()
    assert answers[0].status_code == 409 and "cancelled" in _error(answers[0])["message"]
    with pytest.raises(InputError, match="no queued or running job"):
        client.cancel("cancel-me")
    _wait_workers(client)


@pytest.mark.slow
def test_client_going_away_cancels_its_job(service, client):
    _wait_workers(client)
    restarts = client.health().workers.restarts
    with pytest.raises(httpx.ReadTimeout):
        httpx.post(f"{service}/debug/sleep", json={"seconds": 60, "job_id": "gone"}, timeout=1.0)
    deadline = time.monotonic() + 30
    while "gone" in client.jobs().jobs or client.health().workers.restarts == restarts:
        assert time.monotonic() < deadline, "the job of a client that went away still runs"
        time.sleep(0.05)
    _wait_workers(client)


# --- the bench and the command ---------------------------------------------------------------
@pytest.mark.slow
def test_bench_serve_rows(service, tmp_path, capsys):
    out = tmp_path / "rows.json"
    argv = ["bench", "serve", "--url", service, "--tasks", "tool", "--repeats", "1",
            "--no-motion", "--json", str(out)]  # fmt: skip
    assert main(argv) == 0
    rows = json.loads(out.read_text())
    latency = [r for r in rows if r["kind"] == "latency"]
    assert [r["task"] for r in latency] == ["tool"] and latency[0]["median_s"] > 0
    assert [r["clients"] for r in rows if r["kind"] == "throughput"] == [1, 2]
    assert all(r["solves"] > 0 and "error" not in r for r in rows if r["kind"] == "throughput")
    assert "warm POST /solve latency" in capsys.readouterr().out


def test_serve_on_a_port_in_use_is_an_input_error(capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["serve", "--port", str(port)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error (input): cannot listen on 127.0.0.1:{port}")
