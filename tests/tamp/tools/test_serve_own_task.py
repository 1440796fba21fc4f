"""A plain domain with its geometry declaration through the planning service: sent inline, as
a folder on the server and as published paths, it gives the plan ``tamp solve`` writes."""

from __future__ import annotations

import json
from pathlib import Path

import httpx
import pytest

from tamp.checks.validate import validate_plan
from tamp.core.plan_io import read_plan
from tamp.tools.client import Client, read_task_texts
from tests.tamp.core.test_own_task import without_timings
from tests.tamp.tools.service import running_service

ROOT = Path(__file__).resolve().parents[3]
WORKBENCH = ROOT / "domains" / "workbench"


@pytest.fixture(scope="module")
def service(_test_cache_folder, tmp_path_factory):
    """The URL of a running service (one worker); stopped after the module."""
    log = tmp_path_factory.mktemp("serve") / "serve.log"
    options = ["--workers", "1", "--timeout", "600", "--cache-dir", str(_test_cache_folder)]
    with running_service(options, log) as (url, _process):
        yield url


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The plan ``tamp solve domains/workbench`` writes (the session's result cache)."""
    from tamp.tools.cli import main

    out = tmp_path_factory.mktemp("workbench")
    assert main(["solve", str(WORKBENCH), "--out", str(out), "--quiet"]) == 0
    return read_plan(out / "plan.json")


def test_the_client_sends_the_declaration():
    name, texts = read_task_texts(WORKBENCH)
    assert name == "workbench" and set(texts) == {"domain", "problem", "scene", "geometry"}
    assert texts["geometry"] == (WORKBENCH / "geometry.toml").read_text()
    _, texts = read_task_texts(ROOT / "domains" / "packing")
    assert "geometry" not in texts


@pytest.mark.slow
@pytest.mark.parametrize("how", ["inline", "folder", "paths"])
def test_a_plain_domain_solves_on_the_service(service, reference, how):
    task = WORKBENCH
    if how == "paths":
        task = (WORKBENCH / "domain.pddl", WORKBENCH / "problem.pddl", WORKBENCH / "scene.toml")
    with Client(service) as client:
        answer = client.solve(task, inline=how == "inline")
    assert answer.status == "solved" and answer.valid is True
    assert answer.summary["plan"] == ["(store shelf block)", "(use-tool drill)"]
    assert without_timings(answer.plan) == without_timings(reference)
    assert validate_plan(answer.plan).ok


@pytest.mark.slow
def test_a_declaration_without_an_inline_task_is_422(service):
    r = httpx.post(
        f"{service}/solve", json={"task": "domains/workbench", "geometry": "[actions.x]"}
    )
    assert r.status_code == 422
    assert r.json()["error"]["message"].startswith(
        "request: geometry (the text) comes with an inline task (domain, problem, scene) only"
    )


@pytest.mark.slow
def test_a_bad_inline_declaration_is_the_cli_error(service):
    _, texts = read_task_texts(WORKBENCH)
    texts["geometry"] = texts["geometry"].replace('object = "?p"', 'object = "?q"')
    r = httpx.post(f"{service}/solve", json={**texts, "name": "workbench"})
    assert r.status_code == 422, r.text
    assert r.json()["error"] == {
        "tier": "input",
        "message": "geometry.toml: actions.store.object: action store has no parameter ?q "
        "(its parameters: ?s, ?p)",
    }


@pytest.mark.slow
def test_an_arm_by_its_urdf_plans_on_the_service(service, tmp_path):
    # the xArm7 of examples/robots (a package URL into example-robot-data, published), sent
    # inline: the same plan as `tamp reorient` writes, valid
    from tamp.tools.cli import main

    scene = ROOT / "examples" / "robots" / "xarm7" / "flip.toml"
    local = tmp_path / "plan.json"
    assert main(["reorient", str(scene), "--object", "puzzle_l", "--json", str(local)]) == 0
    with Client(service) as client:
        answer = client.reorient(scene, "puzzle_l", inline=True)
    assert answer.summary["valid"] is True
    plan = answer.plan
    urdf = "package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf"
    assert plan["robot"]["urdf"] == urdf and plan["robot"]["disabled_collisions"]
    assert without_timings(plan) == without_timings(json.loads(local.read_text()))
    assert validate_plan(plan).ok


def test_a_urdf_naming_an_unpublished_mesh_is_refused(tmp_path):
    # a URDF may not read the server's other files for its client: each mesh it names must be
    # published like the scene's own files
    from tamp.formats.paths import FileAccess
    from tamp.tools.serve.admit import check_scene
    from tamp.tools.serve.limits import Limits, Refusal

    mesh = "<mesh filename='{}'/>"
    link = "<link name='base'><collision><geometry>{}</geometry></collision></link>"
    (tmp_path / "arm.urdf").write_text(
        f"<robot name='arm'>{link.format(mesh.format('/etc/passwd.stl'))}</robot>"
    )
    (tmp_path / "own.stl").write_bytes(b"solid x\nendsolid x\n")
    (tmp_path / "ok.urdf").write_text(
        f"<robot name='arm'>{link.format(mesh.format('own.stl'))}</robot>"
    )
    scene = '[robot]\nurdf = "{}"\nflange = "base"\ngripper = "robotiq85"\n'
    access = FileAccess.of([tmp_path])
    with pytest.raises(Refusal) as info:
        check_scene(scene.format("arm.urdf"), "scene.toml", tmp_path, access, Limits())
    assert info.value.status == 403 and "robot.urdf: mesh '/etc/passwd.stl'" in str(info.value)
    check_scene(scene.format("ok.urdf"), "scene.toml", tmp_path, access, Limits())


def test_every_arm_of_a_scene_names_published_files_only(tmp_path):
    from tamp.formats.paths import FileAccess
    from tamp.tools.serve.admit import check_scene
    from tamp.tools.serve.limits import Limits, Refusal

    scene = (
        '[[robots]]\narm = "left"\nname = "panda"\n'
        '[[robots]]\narm = "right"\nurdf = "/etc/arm.urdf"\nflange = "f"\ngripper = "panda"\n'
    )
    with pytest.raises(Refusal) as info:
        check_scene(scene, "scene.toml", tmp_path, FileAccess.of([tmp_path]), Limits())
    assert info.value.status == 403 and "robots[1].urdf" in str(info.value)


@pytest.mark.slow
def test_two_arms_plan_on_the_service(service):
    # a scene of two arms sent inline: the handover plan, valid
    scene = ROOT / "examples" / "arms" / "flip_handover.toml"
    with Client(service) as client:
        answer = client.reorient(scene, "puzzle_l", inline=True)
    assert answer.summary["valid"] is True
    plan = answer.plan
    assert set(plan["arms"]) == {"left", "right"}
    assert set(plan["actions"][0]["arm_trajectories"]) == {"left", "right"}
    assert any(k.get("kind") == "handover" for k in plan["actions"][0]["keyposes"])
    assert validate_plan(plan).ok
