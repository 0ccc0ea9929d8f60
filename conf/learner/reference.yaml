# The reference IOC statement, max over 0 <= w <= 1 by L-BFGS-B with the
# Danskin gradient. Degenerate: the objective is positively homogeneous in w,
# so its supremum is at w = 0 (where the eq. 20 ratio is 0/0) or on the box
# boundary (docs/concepts.md, docs/evaluation.md); shipped for comparison.
name: reference
initial: 1.0
max_iterations: 200
tolerance: 1.0e-9
