# @package _global_
# A small, fast preset of the main job, for CI and a first try: one exercise.
defaults:
  - default

experiment:
  name: quick
  exercises: [lateral_raise]
