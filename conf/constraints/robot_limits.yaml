# Joint position, velocity, acceleration and torque limits of the selected
# robot (the `robot` group), read from its URDF with Pinocchio; acceleration
# limits come from the robot config, since URDF carries none.
- name: robot_limits
  robot: ${robot}
  position: true
  velocity: true
  acceleration: true
  torque: true
