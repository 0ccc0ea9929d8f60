# Joint position, velocity, acceleration and torque limits of the selected
# robot (the `robot` group), read from its URDF with Pinocchio; acceleration
# limits come from the robot config, since URDF carries none. Every
# reproduction is verified on the rolled-out motion (peak / limit per joint).
#   psmkit reproduce model_path=DIR constraints=robot_limits robot=panda
- name: robot_limits
  robot: ${robot}
  position: true
  velocity: true
  acceleration: true
  torque: true
  # [rad/s^2] overriding the robot's (a number or by joint name); null keeps it
  acceleration_limit: null
  # fraction of each robot limit to enforce (a number or by joint name)
  velocity_scale: 1.0
  acceleration_scale: 1.0
  torque_scale: 1.0
  # the plan stays this fraction below each limit (tracking headroom)
  margin: 0.02
