# The shipped 4-DoF shoulder+elbow arm: psmkit_plugins/robots/arm4.urdf, built
# from approximate public figures (see the URDF's header). Position, velocity
# and torque limits are read from the URDF with Pinocchio.
name: arm4
source: psmkit
urdf: arm4.urdf
# demonstration joint -> robot joint (a name, or {joint, sign, offset} for
# q_robot = offset + sign * q_demo)
joint_map:
  shoulder_abduction: shoulder_abduction
  shoulder_flexion: shoulder_flexion
  shoulder_int_rotation: shoulder_int_rotation
  elbow_flexion: elbow_flexion
# [rad/s^2], for every joint or by joint name; URDF carries no acceleration limits.
acceleration_limit: 10.0
# a held object [kg], as a point mass at payload_frame (null: the URDF's last link, the hand);
# 0.5 kg is the arm's published payload
payload_kg: 0.5
payload_frame: null
