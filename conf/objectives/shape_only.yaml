# Shape without tempo: the characteristics that transfer across people
# (DESIGN.md section 5), desired values from the expert.
- {name: discomfort, desired: expert}
- {name: direction, desired: expert}
- {name: curvature, desired: expert}
