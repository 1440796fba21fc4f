"""The file formats: published JSON Schemas, shipped files against them, version constants."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from tamp.formats import (
    KEYPOSE_KIND_NAMES,
    PLAN_FORMAT,
    SCENE_FORMAT,
    SEGMENT_KIND_NAMES,
    parse_scene,
    portable_reference,
    resolve_reference,
)
from tamp.tools.cli import main

ROOT = Path(__file__).resolve().parents[3]
SHIPPED_SCENES = sorted(ROOT.glob("domains/*/scene.toml")) + sorted(
    ROOT.glob("examples/scenes/*.toml")
)


def schema_errors(value, schema: dict, root: dict, path: str = "$") -> list[str]:
    """The errors of ``value`` against a JSON Schema (the subset pydantic emits)."""
    if "$ref" in schema:
        name = schema["$ref"].removeprefix("#/$defs/")
        return schema_errors(value, root["$defs"][name], root, path)
    if "anyOf" in schema:
        options = [schema_errors(value, s, root, path) for s in schema["anyOf"]]
        return [] if any(not o for o in options) else min(options, key=len)
    errors: list[str] = []
    kind = schema.get("type")
    types = {
        "object": dict,
        "array": list,
        "string": str,
        "boolean": bool,
        "null": type(None),
    }
    if kind == "number":
        ok = isinstance(value, int | float) and not isinstance(value, bool)
    elif kind == "integer":
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif kind is not None:
        ok = isinstance(value, types[kind])
    else:
        ok = True
    if not ok:
        return [f"{path}: expected {kind}, got {type(value).__name__}"]
    if "enum" in schema and value not in schema["enum"]:
        errors.append(f"{path}: {value!r} not in {schema['enum']}")
    if "const" in schema and value != schema["const"]:
        errors.append(f"{path}: {value!r} != {schema['const']!r}")
    if isinstance(value, int | float) and not isinstance(value, bool):
        if "minimum" in schema and value < schema["minimum"]:
            errors.append(f"{path}: {value} < {schema['minimum']}")
        if "exclusiveMinimum" in schema and value <= schema["exclusiveMinimum"]:
            errors.append(f"{path}: {value} <= {schema['exclusiveMinimum']}")
    if isinstance(value, str) and len(value) < schema.get("minLength", 0):
        errors.append(f"{path}: shorter than {schema['minLength']}")
    if isinstance(value, list):
        if len(value) < schema.get("minItems", 0) or len(value) > schema.get("maxItems", 1e18):
            errors.append(f"{path}: {len(value)} items")
        if "items" in schema:
            for i, v in enumerate(value):
                errors += schema_errors(v, schema["items"], root, f"{path}[{i}]")
    if isinstance(value, dict):
        props = schema.get("properties", {})
        for key in schema.get("required", []):
            if key not in value:
                errors.append(f"{path}: missing {key!r}")
        extra = schema.get("additionalProperties", True)
        for key, v in value.items():
            if key in props:
                errors += schema_errors(v, props[key], root, f"{path}.{key}")
            elif extra is False:
                errors.append(f"{path}: additional property {key!r}")
            elif isinstance(extra, dict):
                errors += schema_errors(v, extra, root, f"{path}.{key}")
    return errors


def printed_schema(capsys, which: str) -> dict:
    assert main(["schema", which]) == 0
    return json.loads(capsys.readouterr().out)


def object_schemas(node):
    """Every sub-schema with ``properties`` (an object with named keys)."""
    if isinstance(node, dict):
        if "properties" in node:
            yield node
        for v in node.values():
            yield from object_schemas(v)
    elif isinstance(node, list):
        for v in node:
            yield from object_schemas(v)


@pytest.mark.parametrize("which", ["scene", "plan"])
def test_printed_schemas_are_json_and_forbid_additional_properties(capsys, which):
    schema = printed_schema(capsys, which)
    assert schema["$id"].endswith(SCENE_FORMAT if which == "scene" else PLAN_FORMAT)
    objects = list(object_schemas(schema))
    assert len(objects) >= (6 if which == "scene" else 9)
    assert all(o.get("additionalProperties") is False for o in objects)
    assert schema_errors({"no_such_key": 1}, schema, schema)  # the checker itself rejects


def test_cli_schema_rejects_an_unknown_format(capsys):
    with pytest.raises(SystemExit):
        main(["schema", "problem"])
    assert "invalid choice" in capsys.readouterr().err


@pytest.mark.parametrize("path", SHIPPED_SCENES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_shipped_scenes_match_the_schema(capsys, path):
    schema = printed_schema(capsys, "scene")
    data = tomllib.loads(path.read_text())
    assert schema_errors(data, schema, schema) == []
    parse_scene(data, path.name)
    bad = {**data, "objectz": {}}
    assert schema_errors(bad, schema, schema) == ["$: additional property 'objectz'"]


def test_freshly_written_plan_matches_the_schema(capsys, tmp_path):
    from tamp.core.plan_io import read_plan, write_plan
    from tests.tamp.checks.test_validate import Kinematics, build_plan

    schema = printed_schema(capsys, "plan")
    path = write_plan(tmp_path / "plan.json", build_plan(Kinematics()))
    data = read_plan(path)
    assert data["format"] == PLAN_FORMAT
    assert schema_errors(data, schema, schema) == []
    data["actions"][0]["keyposes"][0]["kind"] = "hover"
    assert schema_errors(data, schema, schema) == [
        f"$.actions[0].keyposes[0].kind: 'hover' not in {list(KEYPOSE_KIND_NAMES)}"
    ]


def test_kind_names_are_the_enums_values():
    from lowlevel.trajectory import SegmentKind
    from midlevel.keyposes import KEYPOSE_KINDS, KeyPoseKind

    assert KEYPOSE_KIND_NAMES == KEYPOSE_KINDS == tuple(k.value for k in KeyPoseKind)
    assert SEGMENT_KIND_NAMES == tuple(k.value for k in SegmentKind)
    assert json.dumps([KeyPoseKind.LIFT, SegmentKind.FREE]) == '["lift", "free"]'


def test_package_references_round_trip(tmp_path):
    from lowlevel.robot_loading import example_robot_data_dir

    urdf = example_robot_data_dir() / "robots" / "ur_description" / "urdf" / "ur5_robot.urdf"
    ref = portable_reference(urdf, tmp_path)
    assert ref == "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
    assert resolve_reference(ref, None) == urdf.resolve()
    mine = tmp_path / "robot" / "arm.urdf"
    assert portable_reference(mine, tmp_path / "out") == "../robot/arm.urdf"
    assert resolve_reference("../robot/arm.urdf", tmp_path / "out").resolve() == mine
    from lowlevel.errors import InputError

    with pytest.raises(InputError, match="unknown package 'other'"):
        resolve_reference("package://other/x.urdf", None)


@pytest.mark.slow
def test_plan_carries_every_body_and_the_gripper(tmp_path):
    """A reorient plan holds the geometry of every object and obstacle, the friction and the
    gripper, so that checkers need nothing but the file."""
    import json

    import trimesh

    from tamp.tools.cli import main

    scene = ROOT / "domains" / "packing" / "scene.toml"
    out = tmp_path / "plan.json"
    assert (
        main(["reorient", str(scene), "--object", "item_1", "--no-motion", "--json", str(out)]) == 0
    )
    data = json.loads(out.read_text())
    assert data["world"]["friction"] == 0.3
    for name, expected_volume in (("item_1", 4 * 0.02**3), ("item_2", 4 * 0.02**3)):
        g = data["objects"][name]["geometry"]
        mesh = trimesh.Trimesh(g["vertices"], g["faces"], process=False)
        assert mesh.is_watertight
        assert abs(mesh.volume - expected_volume) < 1e-9  # four 20 mm cubes
    (box,) = data["world"]["obstacles"]
    assert len(box["geometry"]["faces"]) >= 12
    gripper = data["robot"]["gripper"]
    assert gripper["name"] == "panda" and gripper["in_urdf"] is True
    assert gripper["max_width"] == pytest.approx(0.08)
    assert sorted(p["finger_sign"] for p in gripper["parts"] if p["finger_sign"]) == [-1, 1]
    # a plan without a body's geometry is not a plan of this version
    del data["objects"]["item_2"]["geometry"]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    assert main(["validate", str(bad)]) == 1
