# Franka Emika Panda from the example-robot-data package (its installed
# share/example-robot-data/robots/panda_description/urdf/panda.urdf). The four
# arm joints drive the first four robot joints; joints 5-7 and the fingers are
# locked at their neutral value (override with `locked: {panda_joint6: 1.0}`).
name: panda
source: example_robot_data
model: panda
joint_map:
  shoulder_abduction: panda_joint1
  shoulder_flexion: panda_joint2
  shoulder_int_rotation: panda_joint3
  # The Panda's elbow bends the other way: its range is [-3.07, -0.07] rad.
  elbow_flexion: {joint: panda_joint4, sign: -1}
acceleration_limit: 10.0
# a held object [kg], as a point mass at payload_frame (null: the URDF's last link);
# 0: nothing held
payload_kg: 0.0
payload_frame: null
