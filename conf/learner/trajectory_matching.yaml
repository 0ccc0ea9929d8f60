# Bilevel trajectory matching: weights chosen so that the optimal PSM
# reproduces the demonstrations (exact KKT gradient).
name: trajectory_matching
