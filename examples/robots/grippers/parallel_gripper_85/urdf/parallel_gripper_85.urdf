<?xml version="1.0"?>
<!--
  An example two-finger parallel gripper, 85 mm stroke.

  base_link: the mount frame, on the flange face, +z towards the fingers.
  The palm (meshes/palm.stl, in millimetres) is 65 mm tall; the finger rails sit on top of it,
  at z = 67 mm. Each finger is a 20 x 10 x 50 mm box with a 3 mm rubber pad (20 x 3 x 24 mm)
  on its inner face near the tip. finger_left_joint opens the left finger along +y by 0 to
  42.5 mm; finger_right_joint mimics it (multiplier 1) along -y. At joint value 0 the pads
  touch (jaw width 0); fully open they are 85 mm apart.
  tcp: midway between the pads, at the pads' centre (103 mm from the flange).
-->
<robot name="parallel_gripper_85">
  <link name="base_link">
    <visual>
      <geometry>
        <mesh filename="package://parallel_gripper_85/meshes/palm.stl" scale="0.001 0.001 0.001"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="package://parallel_gripper_85/meshes/palm.stl" scale="0.001 0.001 0.001"/>
      </geometry>
    </collision>
  </link>

  <link name="tcp"/>
  <joint name="tcp_joint" type="fixed">
    <parent link="base_link"/>
    <child link="tcp"/>
    <origin xyz="0 0 0.103" rpy="0 0 0"/>
  </joint>

  <link name="finger_left">
    <collision name="body">
      <origin xyz="0 0.008 0.025" rpy="0 0 0"/>
      <geometry>
        <box size="0.020 0.010 0.050"/>
      </geometry>
    </collision>
    <collision name="pad">
      <origin xyz="0 0.0015 0.036" rpy="0 0 0"/>
      <geometry>
        <box size="0.020 0.003 0.024"/>
      </geometry>
    </collision>
  </link>
  <joint name="finger_left_joint" type="prismatic">
    <parent link="base_link"/>
    <child link="finger_left"/>
    <origin xyz="0 0 0.067" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.0425" effort="100" velocity="0.075"/>
  </joint>

  <link name="finger_right">
    <collision name="body">
      <origin xyz="0 -0.008 0.025" rpy="0 0 0"/>
      <geometry>
        <box size="0.020 0.010 0.050"/>
      </geometry>
    </collision>
    <collision name="pad">
      <origin xyz="0 -0.0015 0.036" rpy="0 0 0"/>
      <geometry>
        <box size="0.020 0.003 0.024"/>
      </geometry>
    </collision>
  </link>
  <joint name="finger_right_joint" type="prismatic">
    <parent link="base_link"/>
    <child link="finger_right"/>
    <origin xyz="0 0 0.067" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.0425" effort="100" velocity="0.075"/>
    <mimic joint="finger_left_joint" multiplier="1" offset="0"/>
  </joint>
</robot>
