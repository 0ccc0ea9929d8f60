# GMM over [normalised time, joint positions] with GMR reproduction
# (plugins/gmm.py). Options: components (an integer, or bic to choose
# 1..max_components by BIC); EM settings (covariance regularisation [rad^2],
# iterations, initialisations, fixed seed); samples per time-normalised
# demonstration; reproduction rate [Hz] and smoothing window [s] of the
# differentiator; under phase_velocity_limit, the mean Mahalanobis deviation
# (std) the velocity-limited QP may keep from the GMR mean, the largest time
# stretch, and the QP solver.
name: gmm
n_components: bic
max_components: 8
reg_covar: 1.0e-6
max_iter: 500
n_init: 1
random_state: 0
n_samples_per_demo: 100
rate_hz: 100.0
smoothing_window_s: 0.1
max_deviation: 1.0
max_time_scaling: 10.0
qp_solver: CLARABEL
