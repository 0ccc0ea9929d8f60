# Shape without tempo: the characteristics that transfer across people
# (docs/evaluation.md), desired values from the expert.
- {name: discomfort, desired: expert}
- {name: direction, desired: expert}
- {name: curvature, desired: expert}
