<?xml version="1.0"?>
<!--
  arm4: the 4-DoF shoulder+elbow arm shipped with psmkit.

  APPROXIMATE. Built from the public specification figures of a dual-arm
  collaborative robot used in therapy research (7-axis arms), reduced to the
  four joints of psmkit's arm joint convention (docs/data.md). It is a
  plausible light arm for planning
  and tests, not a calibrated model of any product.

  Frame (base_link): x forward (f), y lateral (L, away from the body on the
  moving side), z up (u); the origin is the shoulder centre. The neutral pose
  (all joints 0) is the arm hanging with the forearm along the upper arm;
  with the elbow at 90 deg the forearm points forward.

  Joints, in the convention's order (axes in the parent frame at q = 0):
    shoulder_abduction     about +x (forward axis)              R_f(q1)
    shoulder_flexion       about -y (lateral axis; + = forward) R_L(q2)
    shoulder_int_rotation  about -z (upper-arm long axis, shoulder -> elbow; + = internal)
    elbow_flexion          about -y at the elbow (0 = straight)

  Public figures used (the 7-axis arm's chain runs through axes 1, 2, 7, 3, 4
  from the shoulder: axis 7 turns the upper arm about its long axis, axis 3
  bends the elbow, axis 4 turns the wrist):
    ranges: shoulder_abduction = axis 1, +-168.5 deg;
            shoulder_flexion = axis 2, -143.5..+43.5 deg, used mirrored as
              -43.5..+143.5 deg (the flexion axis here points the other way,
              so that forward flexion is positive);
            shoulder_int_rotation = axis 7, +-168.5 deg;
            elbow_flexion = axis 3, -123.5..+80 deg, used mirrored as
              -80..+123.5 deg (flexion positive);
            axis 4 (+-290 deg, the wrist) is not one of the four joints
    speeds: 180 deg/s = 3.1416 rad/s on every joint
    payload 0.5 kg: not in this file; the robot config adds it as a point
            mass at the hand (conf/robot/arm4.yaml, payload_kg); reach 0.56 m
            (upper arm 0.30 m + forearm and hand 0.26 m)

  NOT published, chosen as plausible for a light arm; every one of them is in
  this file and nowhere else (masses in kg, lengths in m, torques in N m):
    shoulder housings 0.40 kg and 0.40 kg at the shoulder
    upper arm 1.20 kg, centre of mass 0.14 m from the shoulder, rod-like inertia
    forearm 0.80 kg, centre of mass 0.11 m from the elbow, rod-like inertia
    hand 0.20 kg at 0.26 m from the elbow (the payload comes on top)
    torque limits 20, 20, 8, 8 N m
  URDF carries no acceleration limits: they come from the robot config
  (conf/robot/arm4.yaml).
-->
<robot name="arm4">
  <link name="base_link"/>

  <joint name="shoulder_abduction" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_abduction_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.940880" upper="2.940880" velocity="3.141593" effort="20.0"/>
  </joint>
  <link name="shoulder_abduction_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.40"/>
      <inertia ixx="0.00040" ixy="0" ixz="0" iyy="0.00040" iyz="0" izz="0.00040"/>
    </inertial>
  </link>

  <joint name="shoulder_flexion" type="revolute">
    <parent link="shoulder_abduction_link"/>
    <child link="shoulder_flexion_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.759218" upper="2.504547" velocity="3.141593" effort="20.0"/>
  </joint>
  <link name="shoulder_flexion_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.40"/>
      <inertia ixx="0.00040" ixy="0" ixz="0" iyy="0.00040" iyz="0" izz="0.00040"/>
    </inertial>
  </link>

  <joint name="shoulder_int_rotation" type="revolute">
    <parent link="shoulder_flexion_link"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-2.940880" upper="2.940880" velocity="3.141593" effort="8.0"/>
  </joint>
  <!-- upper arm: rod of 0.30 m, radius 0.04 m; centre of mass 0.14 m below the shoulder -->
  <link name="upper_arm">
    <inertial>
      <origin xyz="0 0 -0.14" rpy="0 0 0"/>
      <mass value="1.20"/>
      <inertia ixx="0.00948" ixy="0" ixz="0" iyy="0.00948" iyz="0" izz="0.00096"/>
    </inertial>
  </link>

  <joint name="elbow_flexion" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0 0 -0.30" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.396263" upper="2.155482" velocity="3.141593" effort="8.0"/>
  </joint>
  <!-- forearm: rod of 0.24 m, radius 0.035 m; centre of mass 0.11 m from the elbow -->
  <link name="forearm">
    <inertial>
      <origin xyz="0 0 -0.11" rpy="0 0 0"/>
      <mass value="0.80"/>
      <inertia ixx="0.00409" ixy="0" ixz="0" iyy="0.00409" iyz="0" izz="0.00049"/>
    </inertial>
  </link>

  <joint name="wrist_mount" type="fixed">
    <parent link="forearm"/>
    <child link="hand"/>
    <origin xyz="0 0 -0.26" rpy="0 0 0"/>
  </joint>
  <!-- hand (0.2 kg), nearly a point mass at the reach of 0.56 m; a payload is added by the robot config -->
  <link name="hand">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.20"/>
      <inertia ixx="0.00006" ixy="0" ixz="0" iyy="0.00006" iyz="0" izz="0.00006"/>
    </inertial>
  </link>
</robot>
