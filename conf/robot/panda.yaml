# Franka Emika Panda from example-robot-data. The four arm joints drive the
# first four robot joints; the others are held at their neutral value.
name: panda
source: example_robot_data
model: panda
joint_map:
  shoulder_abduction: panda_joint1
  shoulder_flexion: panda_joint2
  shoulder_int_rotation: panda_joint3
  elbow_flexion: panda_joint4
acceleration_limit: 10.0
