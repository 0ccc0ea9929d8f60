# The shipped 4-DoF shoulder+elbow arm (approximate public figures, see its URDF).
# joint_map: demonstration joint -> robot joint.
name: arm4
source: psmkit
urdf: arm4.urdf
joint_map:
  shoulder_abduction: shoulder_abduction
  shoulder_flexion: shoulder_flexion
  shoulder_int_rotation: shoulder_int_rotation
  elbow_flexion: elbow_flexion
# [rad/s^2] per robot joint, as URDF carries no acceleration limits.
acceleration_limit: 10.0
