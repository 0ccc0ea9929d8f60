# Discrete DMPs, one per joint (plugins/dmp.py), fitted jointly to all training
# demonstrations by a regularised least-squares QP (CVXPY -> ProxQP).
# Options: Gaussian basis functions per joint; spring-damper alpha, beta
# (beta = alpha / 4 is critically damped); canonical-system constant alpha_z
# (null: alpha / 3); overlap of neighbouring bases; how the forcing term adapts
# to a new start/goal (pastor | difference | none); ridge weight relative to the
# Gram matrix's mean diagonal; temporal scale tau [s] (null: mean demonstration
# duration); integration/controller rate [Hz]; settling after tau (fraction of
# tau) and its tolerance [rad]; the largest slowing a constraint set may ask
# for; ProxQP's absolute tolerance.
name: dmp
n_basis: 20
alpha: 25.0
beta: 6.25
alpha_z: null
basis_overlap: 0.8
forcing_scaling: pastor
regularization: 1.0e-6
tau: null
rate_hz: 100.0
settle_factor: 0.5
goal_tolerance: 1.0e-3
max_time_scaling: 10.0
solver_eps: 1.0e-9
