# The Phase Space Model (plugins/psm/). Options: cut points spanning the phase
# range (s; s - 1 segments), polynomial order of the lateral coordinates (number
# of coefficients, 4 = cubic), controller gains P (stiffness) and D (damping)
# per axis, controller rate [Hz], points per segment where xdot^2 >= eps is
# enforced, and the QP solver.
name: psm
n_cut_points: 6
order: 4
stiffness: 100.0
damping: 20.0
control_rate: 1000.0
positivity_points: 40
solver: proxqp
# Map the expert timing targets (xdot^2, u) onto each reproduction's own phase
# range as the same motion over a longer or shorter range (same duration); off
# keeps them on the phase axis they were learned on. On the built-in set it
# lowers the held-out reproduction RMSE from 0.038 to 0.028 rad (docs/psm.md).
map_timing_targets: true
