# The reference IOC statement, max over 0 <= w <= 1 by L-BFGS-B with the
# Danskin gradient. Degenerate: its supremum is at w = 0, where the eq. 20
# ratio is 0/0 (DESIGN.md section 4, docs/evaluation.md); shipped for comparison.
name: reference
initial: 1.0
max_iterations: 200
tolerance: 1.0e-9
