<?xml version="1.0"?>
<!--
  arm6: a 6-DOF lightweight arm written for rtvla (Airbot-Play-like, not a copy
  of any vendor file).  ~3.5 kg in total, reach ~0.63 m from the shoulder axis.

  Conventions
  - Zero configuration: every link points straight up (+z).  The home pose
    (rtvla.models.arm.HOME_Q) leans the shoulder forward and bends the elbow.
  - "Forward" is +x: a negative joint2 and a positive joint3 / joint5 all tilt
    the chain towards +x.
  - joint1 base yaw (z), joint2 shoulder pitch (-y), joint3 elbow pitch (y),
    joint4 forearm roll (z), joint5 wrist pitch (y), joint6 flange roll (z).
  - Velocity / effort limits are the public Airbot Play spec (DESIGN section 5):
    3.14 rad/s and 18 Nm on joints 1-3, 6.28 rad/s and 3 Nm on joints 4-6.
  - Every link is a solid cylinder along its own z axis; each inertial block is
    the exact inertia of that cylinder about its centre of mass
    (Ixx = Iyy = m (3 r^2 + L^2) / 12, Izz = m r^2 / 2), so all inertias are
    positive definite and satisfy the triangle inequality.
  - Primitive visual geometry only, no collision geometry (the studies need no
    contact), no package URIs, no meshes, nothing fetched from the network.
  - One SimpleTransmission per joint, so Drake's parser creates one
    JointActuator per joint (effort limit taken from <limit effort>).
    Actuation and effort limits are joint-side torques (Drake ignores
    <mechanicalReduction>, which therefore stays 1).
  - Geared servos: each actuator has a rotor inertia and a 36:1 gear ratio
    (drake:rotor_inertia, drake:gear_ratio), so Drake adds the reflected
    inertia rotor_inertia * 36^2 to the joint's diagonal of the mass matrix:
    0.0156 kg m^2 on joints 1-3 (rotor 1.2e-5 kg m^2), 0.0026 kg m^2 on
    joints 4-6 (rotor 2.0e-6 kg m^2). Without it the wrist (link inertias
    ~1e-4 kg m^2) is dominated by coupling from the shoulder, unlike a real
    geared arm; set the values to 0 to get the bare rigid-body arm.

  link     mass kg  radius m  length m
  base     0.70     0.060     0.060   (welded to the world)
  link1    0.55     0.045     0.060
  link2    0.85     0.035     0.270   (upper arm)
  link3    0.50     0.032     0.100   (elbow / proximal forearm)
  link4    0.40     0.030     0.150   (distal forearm)
  link5    0.30     0.030     0.060   (wrist)
  link6    0.20     0.030     0.050   (flange)
  total    3.50
-->
<robot name="arm6" xmlns:drake="http://drake.mit.edu">

  <material name="grey"><color rgba="0.6 0.6 0.62 1"/></material>
  <material name="dark"><color rgba="0.2 0.2 0.22 1"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="0.70"/>
      <inertia ixx="8.4e-4" ixy="0" ixz="0" iyy="8.4e-4" iyz="0" izz="1.26e-3"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.06"/></geometry>
      <material name="dark"/>
    </visual>
  </link>

  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="0.55"/>
      <inertia ixx="4.434e-4" ixy="0" ixz="0" iyy="4.434e-4" iyz="0" izz="5.569e-4"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.06"/></geometry>
      <material name="grey"/>
    </visual>
  </link>

  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.135" rpy="0 0 0"/>
      <mass value="0.85"/>
      <inertia ixx="5.424e-3" ixy="0" ixz="0" iyy="5.424e-3" iyz="0" izz="5.206e-4"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.135" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.27"/></geometry>
      <material name="grey"/>
    </visual>
  </link>

  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="0.50"/>
      <inertia ixx="5.447e-4" ixy="0" ixz="0" iyy="5.447e-4" iyz="0" izz="2.56e-4"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.032" length="0.10"/></geometry>
      <material name="dark"/>
    </visual>
  </link>

  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <mass value="0.40"/>
      <inertia ixx="8.4e-4" ixy="0" ixz="0" iyy="8.4e-4" iyz="0" izz="1.8e-4"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.15"/></geometry>
      <material name="grey"/>
    </visual>
  </link>

  <link name="link5">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="0.30"/>
      <inertia ixx="1.575e-4" ixy="0" ixz="0" iyy="1.575e-4" iyz="0" izz="1.35e-4"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.06"/></geometry>
      <material name="dark"/>
    </visual>
  </link>

  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <mass value="0.20"/>
      <inertia ixx="8.667e-5" ixy="0" ixz="0" iyy="8.667e-5" iyz="0" izz="9.0e-5"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.05"/></geometry>
      <material name="grey"/>
    </visual>
  </link>

  <!-- Tool frame at the flange face; massless, welded to link6. -->
  <link name="tool0"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" velocity="3.14" effort="18"/>
  </joint>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.9" upper="0.2" velocity="3.14" effort="18"/>
  </joint>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.27" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.1" upper="3.1" velocity="3.14" effort="18"/>
  </joint>

  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="6.28" effort="3"/>
  </joint>

  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.7" upper="1.7" velocity="6.28" effort="3"/>
  </joint>

  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" velocity="6.28" effort="3"/>
  </joint>

  <joint name="tool0_fixed" type="fixed">
    <parent link="link6"/>
    <child link="tool0"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
  </joint>

  <transmission name="transmission1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint1"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor1">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:rotor_inertia value="1.2e-5"/>
      <drake:gear_ratio value="36"/>
    </actuator>
  </transmission>
  <transmission name="transmission2">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint2"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor2">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:rotor_inertia value="1.2e-5"/>
      <drake:gear_ratio value="36"/>
    </actuator>
  </transmission>
  <transmission name="transmission3">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint3"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor3">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:rotor_inertia value="1.2e-5"/>
      <drake:gear_ratio value="36"/>
    </actuator>
  </transmission>
  <transmission name="transmission4">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint4"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor4">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:rotor_inertia value="2.0e-6"/>
      <drake:gear_ratio value="36"/>
    </actuator>
  </transmission>
  <transmission name="transmission5">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint5"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor5">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:rotor_inertia value="2.0e-6"/>
      <drake:gear_ratio value="36"/>
    </actuator>
  </transmission>
  <transmission name="transmission6">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint6"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor6">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:rotor_inertia value="2.0e-6"/>
      <drake:gear_ratio value="36"/>
    </actuator>
  </transmission>

</robot>
