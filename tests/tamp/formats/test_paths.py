"""Package URLs are found as ROS tools find packages: example-robot-data's share folder, a
package folder under ROS_PACKAGE_PATH (ROS 1), ``share/NAME`` under AMENT_PREFIX_PATH (ROS 2)."""

from __future__ import annotations

from pathlib import Path

import pytest

from lowlevel.errors import InputError
from tamp.formats.paths import AccessDenied, find_package, resolve_reference


def _package(root: Path, name: str, *, xml: bool = True) -> Path:
    folder = root / name
    (folder / "urdf").mkdir(parents=True)
    (folder / "urdf" / "arm.urdf").write_text("<robot name='arm'/>")
    if xml:
        (folder / "package.xml").write_text(f"<package><name>{name}</name></package>")
    return folder


@pytest.fixture
def no_ros(monkeypatch):
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)


def test_a_ros1_package_is_found_below_ros_package_path(tmp_path, monkeypatch, no_ros):
    src = tmp_path / "catkin_ws" / "src"
    folder = _package(src / "robots", "my_arm_description")
    monkeypatch.setenv("ROS_PACKAGE_PATH", f"{tmp_path / 'elsewhere'}:{src}")
    found = resolve_reference("package://my_arm_description/urdf/arm.urdf", None)
    assert found == (folder / "urdf" / "arm.urdf").resolve()
    assert find_package("my_arm_description")[0] == folder.resolve()


def test_a_folder_without_package_xml_is_not_a_ros1_package(tmp_path, monkeypatch, no_ros):
    _package(tmp_path, "loose", xml=False)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path))
    with pytest.raises(InputError, match="unknown package 'loose'"):
        resolve_reference("package://loose/urdf/arm.urdf", None)


def test_a_ros2_package_is_found_in_an_ament_prefix(tmp_path, monkeypatch, no_ros):
    folder = _package(tmp_path / "install" / "share", "my_arm", xml=False)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "install"))
    found = resolve_reference("package://my_arm/urdf/arm.urdf", None, field="robot.urdf")
    assert found == (folder / "urdf" / "arm.urdf").resolve()


def test_ros_package_path_comes_before_ament(tmp_path, monkeypatch, no_ros):
    ros = _package(tmp_path / "ros1", "arm")
    _package(tmp_path / "ros2" / "share", "arm")
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ros1"))
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "ros2"))
    assert find_package("arm")[0] == ros.resolve()


def test_an_unknown_package_names_what_was_searched(tmp_path, monkeypatch, no_ros):
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ws"))
    with pytest.raises(InputError) as err:
        resolve_reference("package://nowhere/arm.urdf", None, field="robot.urdf")
    text = str(err.value)
    assert text.startswith("robot.urdf: unknown package 'nowhere'")
    assert "example-robot-data" in text and str(tmp_path / "ws") in text
    assert "AMENT_PREFIX_PATH: not set" in text


def test_a_url_leaving_a_ros_package_is_refused(tmp_path, monkeypatch, no_ros):
    _package(tmp_path / "ws", "arm")
    (tmp_path / "secret.txt").write_text("x")
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ws"))
    with pytest.raises(AccessDenied, match="leaves the arm package"):
        resolve_reference("package://arm/../../secret.txt", None, field="robot.urdf")


def test_the_shipped_robots_still_resolve(no_ros):
    ref = "package://example-robot-data/robots/panda_description/urdf/panda.urdf"
    assert resolve_reference(ref, None).is_file()


def test_a_scene_names_its_robot_by_a_ros_package_url(tmp_path, monkeypatch, no_ros):
    from tamp.core.scene import load_scene

    folder = _package(tmp_path / "ws", "my_arm")
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ws"))
    shipped = Path(__file__).resolve().parents[3] / "examples" / "scenes" / "puzzle_flip.toml"
    text = shipped.read_text().replace(
        '[robot]\nname = "panda"',
        '[robot]\nurdf = "package://my_arm/urdf/arm.urdf"\ntcp_frame = "tcp"',
    )
    assert "package://my_arm" in text
    scene_file = tmp_path / "scene.toml"
    scene_file.write_text(text)
    scene = load_scene(scene_file)
    assert Path(scene.robot.urdf) == (folder / "urdf" / "arm.urdf").resolve()
    monkeypatch.delenv("ROS_PACKAGE_PATH")
    with pytest.raises(InputError, match="robot.urdf: unknown package 'my_arm'"):
        load_scene(scene_file)
