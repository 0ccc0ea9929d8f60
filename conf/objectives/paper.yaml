# The published Table I choice of desired values: effort and kinetic energy
# toward zero, discomfort toward the neutral pose q^N, direction and curvature
# toward zero. Expect slow reproductions (timing collapse, docs/psm.md).
# q^N in the arm joint convention (rad): the arm hanging, forearm pointing
# forward (shoulder_abduction, shoulder_flexion, shoulder_int_rotation, elbow_flexion).
- {name: effort, desired: zero}
- {name: kinetic_energy, desired: zero}
- {name: discomfort, desired: [0.0, 0.0, 0.0, 1.5707963267948966]}
- {name: direction, desired: zero}
- {name: curvature, desired: zero}
