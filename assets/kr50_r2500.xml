<!-- brickgrasp: KUKA KR 50 R2500, the arm alone, in MJCF: the twin of assets/kr50_r2500.urdf
     (the same bodies, joints, ranges, masses and primitive shapes; tests/robot_mjcf.rs checks
     that both give the same robot). Angles are in degrees (MJCF's default): ranges
     A1 +-185, A2 -175..60, A3 -120..170, A4 +-180, A5 +-125, A6 +-350. Axes follow KUKA
     signs: A1 about -z, A2/A3/A5 about +y, A4/A6 about -x. The site `tool0` is the flange
     frame (z out of the flange), where `[robot.gripper]` mounts a gripper. MuJoCo reads
     this file as it is (for the physics comparison of issue #29); brickgrasp reads it with
     `[robot] mjcf = "assets/kr50_r2500.xml"`. -->
<mujoco model="kuka_kr50_r2500">
  <compiler angle="degree" autolimits="true"/>
  <default>
    <joint type="hinge" limited="true"/>
    <geom type="cylinder" rgba="0.96 0.45 0.05 1"/>
    <default class="black">
      <geom rgba="0.12 0.12 0.13 1"/>
    </default>
    <default class="silver">
      <geom rgba="0.7 0.7 0.72 1"/>
    </default>
    <default class="wrist">
      <joint axis="-1 0 0"/>
    </default>
  </default>
  <worldbody>
    <body name="base_link" childclass="black">
      <inertial pos="0 0 0.1" mass="120" diaginertia="3.667 3.667 6.534"/>
      <geom pos="0 0 0.1" size="0.33 0.1"/>
      <body name="link_1" childclass="main">
        <joint name="joint_a1" axis="0 0 -1" range="-185 185"/>
        <inertial pos="0.04 0 0.39" mass="170" diaginertia="4.57867 5.37767 6.28433"/>
        <geom type="box" pos="0.04 0 0.39" size="0.25 0.22 0.18"/>
        <body name="link_2" pos="0.175 0 0.575">
          <joint name="joint_a2" axis="0 1 0" range="-175 60"/>
          <inertial pos="0.645 0 0" mass="120" diaginertia="0.864 17.073 17.073"/>
          <geom pos="0.645 0 0" euler="0 90 0" size="0.12 0.525"/>
          <geom euler="90 0 0" size="0.17 0.15"/>
          <body name="link_3" pos="1.29 0 0">
            <joint name="joint_a3" axis="0 1 0" range="-120 170"/>
            <inertial pos="0.15 0 0.05" mass="80" diaginertia="1.2 2.26667 2.26667"/>
            <geom type="box" pos="0.15 0 0.05" size="0.23 0.15 0.15"/>
            <body name="link_4" pos="0.5 0 0.05">
              <joint name="joint_a4" class="wrist" range="-180 180"/>
              <inertial pos="0.25 0 0" mass="30" diaginertia="0.1215 0.567 0.567"/>
              <geom fromto="0.05 0 0 0.42 0 0" size="0.09"/>
              <body name="link_5" pos="0.535 0 0">
                <joint name="joint_a5" axis="0 1 0" range="-125 125"/>
                <inertial pos="0.03 0 0" mass="15" diaginertia="0.056 0.048 0.056"/>
                <geom axisangle="1 0 0 90" size="0.08 0.085"/>
                <geom pos="0.09 0 0" zaxis="1 0 0" size="0.065 0.035"/>
                <body name="link_6" pos="0.185 0 0" childclass="silver">
                  <joint name="joint_a6" class="wrist" range="-350 350"/>
                  <inertial pos="-0.02 0 0" mass="3" diaginertia="0.0059535 0.00337675 0.00337675"/>
                  <geom pos="-0.02 0 0" quat="0.7071067811865476 0 0.7071067811865476 0" size="0.063 0.02"/>
                  <site name="tool0" euler="0 90 0"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
