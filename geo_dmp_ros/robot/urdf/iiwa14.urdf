<?xml version="1.0"?>
<!--
  KUKA LBR iiwa 14 R820 with an ATI-style force/torque sensor and two grinding tools, written
  for geo_dmp_ros from published figures (no third-party URDF or mesh was copied).

  Kinematics (KUKA data sheet): joint offsets 0.1575, 0.2025, 0.2045, 0.2155, 0.1845, 0.2155,
  0.081 m, flange 0.045 m; joint axes z, y, z, -y, z, y, z. Every link frame is parallel to the
  base frame in the zero configuration (arm straight up), so each joint origin is a pure
  translation along z.
  Limits (KUKA data sheet): position +-170, 120, 170, 120, 170, 120, 175 deg; velocity 85, 85,
  100, 75, 130, 135, 135 deg/s; torque 320, 320, 176, 176, 110, 40, 40 N m.

  Dynamics: masses, centres of mass and principal moments of inertia of links 1-7 are the public
  iiwa 14 parameters of the Explicit robotics toolbox documentation (explicit-robotics, "Kuka LBR
  iiwa14": COMs given in the base frame at the zero configuration, principal axes parallel to
  the base axes there); the COMs below are those points minus each link frame's origin. One
  exception: link 3's published moments (0.02, 0.02, 0.06) violate the triangle inequality
  (no rigid body has them), so link 3 uses (0.02, 0.02, 0.01). The base link mass is nominal (it
  does not move). Sensor and tool masses are estimates of an ATI Gamma-class sensor (0.255 kg),
  a pneumatic deburring pen (0.45 kg) and a small disc grinder (0.9 kg), inertias of solid
  cylinders. Reflected rotor inertia (armature) is not in URDF; the MuJoCo scene adds it.

  Tools: both are mounted on the sensor's tool-side face in this file; the robot loader
  (geo_dmp_ros.robot.model.load_urdf) removes the tool that is not mounted, so pinocchio and
  MuJoCo always see the same single-tool arm. TCP frames have z along the tool, pointing INTO
  the part (the pressing direction), turned half a turn about z from the flange, so that with
  the arm reaching forward and the tool pointing down, x_tool points forward (+x world, the
  parts' default feed direction) in the middle of joint 7's range.

  Collision: only the tool tips have <collision> elements (the contact with the workpiece);
  the arm links are visual only.
-->
<robot name="iiwa14">
  <!-- MuJoCo compiler options (ignored by urdfdom/pinocchio): keep fixed links as bodies so
       the sensor and TCP frames survive, keep visuals, angles in radians. -->
  <mujoco>
    <compiler fusestatic="false" discardvisual="false" angle="radian" balanceinertia="false"/>
  </mujoco>

  <material name="iiwa_white"><color rgba="0.92 0.92 0.90 1"/></material>
  <material name="iiwa_orange"><color rgba="0.95 0.45 0.10 1"/></material>
  <material name="dark"><color rgba="0.15 0.15 0.17 1"/></material>
  <material name="steel"><color rgba="0.60 0.62 0.65 1"/></material>
  <material name="abrasive"><color rgba="0.55 0.25 0.15 1"/></material>

  <link name="iiwa_link_0">
    <inertial>
      <origin xyz="-0.02 0 0.07" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.11" length="0.15"/></geometry>
      <material name="dark"/>
    </visual>
  </link>

  <joint name="iiwa_joint_1" type="revolute">
    <parent link="iiwa_link_0"/>
    <child link="iiwa_link_1"/>
    <origin xyz="0 0 0.1575" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597" upper="2.9670597" effort="320" velocity="1.4835299"/>
  </joint>
  <link name="iiwa_link_1">
    <inertial>
      <origin xyz="0 -0.014 0.097" rpy="0 0 0"/>
      <mass value="6.404"/>
      <inertia ixx="0.069" ixy="0" ixz="0" iyy="0.071" iyz="0" izz="0.02"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.2"/></geometry>
      <material name="iiwa_white"/>
    </visual>
  </link>

  <joint name="iiwa_joint_2" type="revolute">
    <parent link="iiwa_link_1"/>
    <child link="iiwa_link_2"/>
    <origin xyz="0 0 0.2025" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951" upper="2.0943951" effort="320" velocity="1.4835299"/>
  </joint>
  <link name="iiwa_link_2">
    <inertial>
      <origin xyz="0 0.003 0.064" rpy="0 0 0"/>
      <mass value="7.89"/>
      <inertia ixx="0.08" ixy="0" ixz="0" iyy="0.08" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.08" length="0.16"/></geometry>
      <material name="iiwa_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.11" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.19"/></geometry>
      <material name="iiwa_white"/>
    </visual>
  </link>

  <joint name="iiwa_joint_3" type="revolute">
    <parent link="iiwa_link_2"/>
    <child link="iiwa_link_3"/>
    <origin xyz="0 0 0.2045" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597" upper="2.9670597" effort="176" velocity="1.7453293"/>
  </joint>
  <link name="iiwa_link_3">
    <inertial>
      <origin xyz="0 0.019 0.126" rpy="0 0 0"/>
      <mass value="2.54"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2"/></geometry>
      <material name="iiwa_white"/>
    </visual>
  </link>

  <joint name="iiwa_joint_4" type="revolute">
    <parent link="iiwa_link_3"/>
    <child link="iiwa_link_4"/>
    <origin xyz="0 0 0.2155" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.0943951" upper="2.0943951" effort="176" velocity="1.3089969"/>
  </joint>
  <link name="iiwa_link_4">
    <inertial>
      <origin xyz="0 -0.009 0.086" rpy="0 0 0"/>
      <mass value="4.82"/>
      <inertia ixx="0.04" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
      <material name="iiwa_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.095" rpy="0 0 0"/>
      <geometry><cylinder radius="0.062" length="0.17"/></geometry>
      <material name="iiwa_white"/>
    </visual>
  </link>

  <joint name="iiwa_joint_5" type="revolute">
    <parent link="iiwa_link_4"/>
    <child link="iiwa_link_5"/>
    <origin xyz="0 0 0.1845" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597" upper="2.9670597" effort="110" velocity="2.2689280"/>
  </joint>
  <link name="iiwa_link_5">
    <inertial>
      <origin xyz="0 -0.013 0.094" rpy="0 0 0"/>
      <mass value="1.76"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.11" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
      <material name="iiwa_white"/>
    </visual>
  </link>

  <joint name="iiwa_joint_6" type="revolute">
    <parent link="iiwa_link_5"/>
    <child link="iiwa_link_6"/>
    <origin xyz="0 0 0.2155" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951" upper="2.0943951" effort="40" velocity="2.3561945"/>
  </joint>
  <link name="iiwa_link_6">
    <inertial>
      <origin xyz="0 -0.002 0.016" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.007" ixy="0" ixz="0" iyy="0.006" iyz="0" izz="0.005"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="iiwa_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.07"/></geometry>
      <material name="iiwa_white"/>
    </visual>
  </link>

  <joint name="iiwa_joint_7" type="revolute">
    <parent link="iiwa_link_6"/>
    <child link="iiwa_link_7"/>
    <origin xyz="0 0 0.081" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543262" upper="3.0543262" effort="40" velocity="2.3561945"/>
  </joint>
  <link name="iiwa_link_7">
    <inertial>
      <origin xyz="0 0 0.0096" rpy="0 0 0"/>
      <mass value="0.42"/>
      <inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="0.0005"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.045"/></geometry>
      <material name="dark"/>
    </visual>
  </link>

  <!-- Flange: the mounting face, 0.045 m above joint 7's origin. -->
  <joint name="iiwa_flange_joint" type="fixed">
    <parent link="iiwa_link_7"/>
    <child link="iiwa_flange"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>
  <link name="iiwa_flange"/>

  <!-- F/T sensor (ATI Gamma class): 33.3 mm thick; its frame is the measurement reference on
       the tool-side face, z along the tool. -->
  <joint name="ft_sensor_joint" type="fixed">
    <parent link="iiwa_flange"/>
    <child link="ft_sensor"/>
    <origin xyz="0 0 0.0333" rpy="0 0 0"/>
  </joint>
  <link name="ft_sensor">
    <inertial>
      <origin xyz="0 0 -0.01665" rpy="0 0 0"/>
      <mass value="0.255"/>
      <inertia ixx="1.13e-4" ixy="0" ixz="0" iyy="1.13e-4" iyz="0" izz="1.79e-4"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.01665" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.0333"/></geometry>
      <material name="steel"/>
    </visual>
  </link>

  <!-- Tool 1: pneumatic deburring pen for the chamfer; 3 mm radius burr tip. -->
  <joint name="tool_pen_joint" type="fixed">
    <parent link="ft_sensor"/>
    <child link="tool_pen"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool_pen">
    <inertial>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="8.7e-4" ixy="0" ixz="0" iyy="8.7e-4" iyz="0" izz="5.8e-5"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.016" length="0.15"/></geometry>
      <material name="iiwa_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.1585" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.017"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.170" rpy="0 0 0"/>
      <geometry><sphere radius="0.003"/></geometry>
    </collision>
  </link>
  <joint name="tool_pen_tcp_joint" type="fixed">
    <parent link="tool_pen"/>
    <child link="tool_pen_tcp"/>
    <origin xyz="0 0 0.173" rpy="0 0 3.14159265358979"/>
  </joint>
  <link name="tool_pen_tcp"/>

  <!-- Tool 2: disc grinder for surfaces; its crowned compliant pad contacts the part like a
       20 mm radius sphere (a flat disc on a curved part would touch on its rim). -->
  <joint name="tool_disc_joint" type="fixed">
    <parent link="ft_sensor"/>
    <child link="tool_disc"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool_disc">
    <inertial>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <mass value="0.9"/>
      <inertia ixx="1.36e-3" ixy="0" ixz="0" iyy="1.36e-3" iyz="0" izz="5.5e-4"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.11"/></geometry>
      <material name="iiwa_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.114" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.008"/></geometry>
      <material name="abrasive"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.120" rpy="0 0 0"/>
      <geometry><sphere radius="0.02"/></geometry>
    </collision>
  </link>
  <joint name="tool_disc_tcp_joint" type="fixed">
    <parent link="tool_disc"/>
    <child link="tool_disc_tcp"/>
    <origin xyz="0 0 0.140" rpy="0 0 3.14159265358979"/>
  </joint>
  <link name="tool_disc_tcp"/>
</robot>
