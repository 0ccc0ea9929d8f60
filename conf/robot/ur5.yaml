# Universal Robots UR5 from the example-robot-data package (its installed
# share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf). The four
# arm joints drive the first four robot joints; wrist 2 and 3 are locked at
# their neutral value.
name: ur5
source: example_robot_data
model: ur5
joint_map:
  shoulder_abduction: shoulder_pan_joint
  shoulder_flexion: shoulder_lift_joint
  shoulder_int_rotation: elbow_joint
  elbow_flexion: wrist_1_joint
acceleration_limit: 10.0
# a held object [kg], as a point mass at payload_frame (null: the URDF's last link);
# 0: nothing held
payload_kg: 0.0
payload_frame: null
