<?xml version="1.0"?>
<!-- brickgrasp: an OnRobot 2FGP20-like parallel gripper, a URDF fragment mounted on an arm's
     flange by `[robot.gripper]` (its root link, gripper_body, is fixed to the mount link).
     Dimensions chosen here: body 100 x 160 x 90 mm on the flange (z out of the flange), two
     30 x 15 x 80 mm fingers moving along y, open at 0 (inner faces 130 mm apart), closing by up
     to 40 mm each; the TCP (link `tcp`) sits between the fingertips, 150 mm from the flange.
     Mass 2.8 kg (body 2.5, fingers 0.15 each). -->
<robot name="onrobot_2fgp20">
  <material name="gripper_grey"><color rgba="0.55 0.57 0.6 1"/></material>
  <material name="gripper_dark"><color rgba="0.2 0.22 0.25 1"/></material>
  <link name="gripper_body">
    <inertial>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.00702083" ixy="0" ixz="0" iyy="0.00377083" iyz="0" izz="0.00741667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><box size="0.1 0.16 0.09"/></geometry>
      <material name="gripper_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><box size="0.1 0.16 0.09"/></geometry>
    </collision>
  </link>

  <link name="finger_left">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="8.28125e-05" ixy="0" ixz="0" iyy="9.125e-05" iyz="0" izz="1.40625e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><box size="0.03 0.015 0.08"/></geometry>
      <material name="gripper_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><box size="0.03 0.015 0.08"/></geometry>
    </collision>
  </link>

  <link name="finger_right">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="8.28125e-05" ixy="0" ixz="0" iyy="9.125e-05" iyz="0" izz="1.40625e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><box size="0.03 0.015 0.08"/></geometry>
      <material name="gripper_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><box size="0.03 0.015 0.08"/></geometry>
    </collision>
  </link>

  <link name="tcp">
  </link>

  <joint name="finger_left_joint" type="prismatic">
    <parent link="gripper_body"/>
    <child link="finger_left"/>
    <origin xyz="0 0.0725 0.09" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.04" effort="140" velocity="0.1"/>
  </joint>
  <joint name="finger_right_joint" type="prismatic">
    <parent link="gripper_body"/>
    <child link="finger_right"/>
    <origin xyz="0 -0.0725 0.09" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="140" velocity="0.1"/>
  </joint>
  <joint name="gripper_tcp" type="fixed">
    <parent link="gripper_body"/>
    <child link="tcp"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
  </joint>
</robot>
