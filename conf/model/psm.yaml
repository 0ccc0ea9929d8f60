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
handover_fraction: 0.005 # hand over to the stopping profile no later than this fraction of the phase range before the goal
verify_points: 200       # points per segment where the constraint rows are verified
# Map the expert timing targets (xdot^2, u) onto each reproduction's own phase
# range as the same motion over a longer or shorter range (same duration); off
# keeps them on the phase axis they were learned on (docs/psm.md).
map_timing_targets: true
# Anchor the expert path targets (position, direction) on each reproduction's own
# start and goal: the therapist's shape carried from a new person's start to their
# goal, which lie off the therapist's path (docs/psm.md); off plans every
# reproduction along the therapist's own mean path.
anchor_path: true
# Where the expert timing targets come from: "progress" (the training
# demonstrations' mean progress in normalised time, laid over their phase range in
# their mean duration) or "phase" (the mean of their xdot^2(x) and u(x) at equal
# phase, which sags towards rest where only some of them have started or stopped).
timing_targets: progress
# Fraction of the phase range over which the timing targets are blended onto the
# plan's own start and goal speed (0: off; docs/psm.md).
timing_blend: 0.05
