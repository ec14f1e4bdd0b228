<?xml version="1.0"?>
<!-- brickgrasp: KUKA KR 50 R2500, the arm alone; the gripper is a description of its own
     (assets/grippers/onrobot_2fgp20.urdf), mounted on `tool0` by `[robot.gripper]`.
     Kinematics from the public KR 50 R2500 description (metres, radians in the file; degrees below):
     base to A2 575 mm, A1-A2 offset 175 mm, A2-A3 1290 mm, A3-A4 offset 50 mm, A3 to wrist centre 1035 mm,
     wrist centre to flange 185 mm. At all-zero joints the wrist centre is at (2500, 0, 625) mm.
     Axes follow KUKA signs: A1 about -z, A2/A3/A5 about +y, A4/A6 about -x.
     Ranges (deg): A1 +-185, A2 -175..60, A3 -120..170, A4 +-180, A5 +-125, A6 +-350.
     Speeds (deg/s): 175, 158, 175, 250, 250, 360. Masses: arm 538 kg (links 1-6 418 kg on a 120 kg base).
     Collision/visual shapes are primitives that envelope the real links. tool0 is the flange
     frame: z out of the flange. -->
<robot name="kuka_kr50_r2500">
  <material name="kuka_orange"><color rgba="0.96 0.45 0.05 1"/></material>
  <material name="kuka_black"><color rgba="0.12 0.12 0.13 1"/></material>
  <material name="kuka_silver"><color rgba="0.7 0.7 0.72 1"/></material>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="120.0"/>
      <inertia ixx="3.667" ixy="0" ixz="0" iyy="3.667" iyz="0" izz="6.534"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.33" length="0.2"/></geometry>
      <material name="kuka_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.33" length="0.2"/></geometry>
    </collision>
  </link>

  <link name="link_1">
    <inertial>
      <origin xyz="0.04 0 0.39" rpy="0 0 0"/>
      <mass value="170.0"/>
      <inertia ixx="4.57867" ixy="0" ixz="0" iyy="5.37767" iyz="0" izz="6.28433"/>
    </inertial>
    <visual>
      <origin xyz="0.04 0 0.39" rpy="0 0 0"/>
      <geometry><box size="0.5 0.44 0.36"/></geometry>
      <material name="kuka_orange"/>
    </visual>
    <collision>
      <origin xyz="0.04 0 0.39" rpy="0 0 0"/>
      <geometry><box size="0.5 0.44 0.36"/></geometry>
    </collision>
  </link>

  <link name="link_2">
    <inertial>
      <origin xyz="0.645 0 0" rpy="0 0 0"/>
      <mass value="120.0"/>
      <inertia ixx="0.864" ixy="0" ixz="0" iyy="17.073" iyz="0" izz="17.073"/>
    </inertial>
    <visual>
      <origin xyz="0.645 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.12" length="1.05"/></geometry>
      <material name="kuka_orange"/>
    </visual>
    <collision>
      <origin xyz="0.645 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.12" length="1.05"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.17" length="0.3"/></geometry>
      <material name="kuka_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.17" length="0.3"/></geometry>
    </collision>
  </link>

  <link name="link_3">
    <inertial>
      <origin xyz="0.15 0 0.05" rpy="0 0 0"/>
      <mass value="80.0"/>
      <inertia ixx="1.2" ixy="0" ixz="0" iyy="2.26667" iyz="0" izz="2.26667"/>
    </inertial>
    <visual>
      <origin xyz="0.15 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.46 0.3 0.3"/></geometry>
      <material name="kuka_orange"/>
    </visual>
    <collision>
      <origin xyz="0.15 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.46 0.3 0.3"/></geometry>
    </collision>
  </link>

  <link name="link_4">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="30.0"/>
      <inertia ixx="0.1215" ixy="0" ixz="0" iyy="0.567" iyz="0" izz="0.567"/>
    </inertial>
    <visual>
      <origin xyz="0.235 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.09" length="0.37"/></geometry>
      <material name="kuka_orange"/>
    </visual>
    <collision>
      <origin xyz="0.235 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.09" length="0.37"/></geometry>
    </collision>
  </link>

  <link name="link_5">
    <inertial>
      <origin xyz="0.03 0 0" rpy="0 0 0"/>
      <mass value="15.0"/>
      <inertia ixx="0.056" ixy="0" ixz="0" iyy="0.048" iyz="0" izz="0.056"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.08" length="0.17"/></geometry>
      <material name="kuka_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.08" length="0.17"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.09 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.065" length="0.07"/></geometry>
      <material name="kuka_orange"/>
    </visual>
    <collision>
      <origin xyz="0.09 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.065" length="0.07"/></geometry>
    </collision>
  </link>

  <link name="link_6">
    <inertial>
      <origin xyz="-0.02 0 0" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.0059535" ixy="0" ixz="0" iyy="0.00337675" iyz="0" izz="0.00337675"/>
    </inertial>
    <visual>
      <origin xyz="-0.02 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.063" length="0.04"/></geometry>
      <material name="kuka_silver"/>
    </visual>
    <collision>
      <origin xyz="-0.02 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.063" length="0.04"/></geometry>
    </collision>
  </link>

  <link name="tool0">
  </link>


  <joint name="joint_a1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-3.228859" upper="3.228859" effort="20000" velocity="3.054326"/>
  </joint>
  <joint name="joint_a2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.175 0 0.575" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.054326" upper="1.047198" effort="20000" velocity="2.757620"/>
  </joint>
  <joint name="joint_a3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="1.29 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.967060" effort="10000" velocity="3.054326"/>
  </joint>
  <joint name="joint_a4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0.5 0 0.05" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-3.141593" upper="3.141593" effort="2000" velocity="4.363323"/>
  </joint>
  <joint name="joint_a5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0.535 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.181662" upper="2.181662" effort="2000" velocity="4.363323"/>
  </joint>
  <joint name="joint_a6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0.185 0 0" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-6.108652" upper="6.108652" effort="1000" velocity="6.283185"/>
  </joint>
  <joint name="flange_tool0" type="fixed">
    <parent link="link_6"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
</robot>
