# Bilevel trajectory matching: normalised weights chosen so that the optimal
# PSM reproduces the training demonstrations' lateral path and kinetic energy
# (exact gradient through the KKT system of the inner QP), L-BFGS-B on a
# softmax parametrisation within exp(+-bound) of uniform.
name: trajectory_matching
characteristics: [position, kinetic_energy]
max_iterations: 30
bound: 4.0
tolerance: 1.0e-6
# Match each training demonstration as the robot reproduces it (first pose at
# rest to last pose at rest; `expert`: from its own start state, free end), with
# the desired values of the other demonstrations (leave_one_out); one free weight
# per characteristic group (`basis`: one per basis) on top of the consistency
# learner's per-basis scale (`expert_mean`: 1 / the expert's mean value).
contexts: reproduction
leave_one_out: true
tie: group
scale: consistency
