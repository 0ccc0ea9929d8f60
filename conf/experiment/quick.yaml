# @package _global_
# A small, fast preset of the main job, for CI and a first try: one exercise,
# three held-out reproductions, one of them under each limit.
defaults:
  - default

experiment:
  name: quick
  exercises: [lateral_raise]
  reproduction:
    held_out: 3
    constrained_held_out: 1
