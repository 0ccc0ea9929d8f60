# Bilevel trajectory matching: normalised weights chosen so that the optimal
# PSM reproduces the training demonstrations' lateral path and kinetic energy
# (exact gradient through the KKT system of the inner QP), L-BFGS-B on a
# softmax parametrisation within exp(+-bound) of uniform.
name: trajectory_matching
characteristics: [position, kinetic_energy]
max_iterations: 30
bound: 4.0
tolerance: 1.0e-6
