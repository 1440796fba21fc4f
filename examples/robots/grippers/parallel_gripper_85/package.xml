<?xml version="1.0"?>
<package format="2">
  <name>parallel_gripper_85</name>
  <version>0.1.0</version>
  <description>An example two-finger parallel gripper with an 85 mm stroke: a convex palm mesh,
    box fingers with rubber pads, one prismatic finger joint and a second one mimicking it.</description>
  <maintainer email="nobody@example.com">example</maintainer>
  <license>BSD</license>
  <buildtool_depend>catkin</buildtool_depend>
</package>
