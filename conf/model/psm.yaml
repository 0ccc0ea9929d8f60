# The Phase Space Model (plugins/psm/). Every option of the model is a key here,
# so `model.<key>=...` overrides it as written and `--cfg job` shows the defaults.
name: psm
n_cut_points: 6          # cut points spanning the phase range (s; s - 1 segments)
order: 4                 # coefficients per segment of the lateral polynomials (4 = cubic)
stiffness: 100.0         # P of the phase-indexed feedback, per axis [1/s^2]
damping: 20.0            # D [1/s]
control_rate: 1000.0     # controller rate [Hz]
positivity_points: 40    # points per segment where xdot^2 >= min_energy is imposed
solver: proxqp           # proxqp (proxsuite directly), proxqp_cvxpy, osqp or clarabel (through CVXPY)
min_energy: 1.0e-4       # the eps of xdot^2 >= eps [rad^2/s^2]
max_reversal: 0.25       # a training demonstration may fall back in phase by this fraction of its range
min_alignment: 0.5       # ... and must make at least this cosine with the main axis
settle_tolerance: 5.0e-4 # the rollout ends once the goal is held within this [rad]
terminal_stiffness: null # stiffness of the terminal PD (null: 4 x stiffness)
verify_points: 200       # points per segment where the constraint rows are verified
# Map the expert timing targets (xdot^2, u) onto each reproduction's own phase
# range as the same motion over a longer or shorter range (same duration); off
# keeps them on the phase axis they were learned on (docs/psm.md).
map_timing_targets: true
