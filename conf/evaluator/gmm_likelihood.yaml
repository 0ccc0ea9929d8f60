# Covariance-weighted (Mahalanobis) distance of a demonstration from the GMR
# mean of a GMM over [normalised time, joint positions], averaged over time,
# per joint and in total (plugins/gmm.py); metric nll scores the negative
# log-likelihood under the conditional mixture instead. The GMM options are
# those of the gmm model; a fitted gmm model's own mixture is used when given.
name: gmm_likelihood
metric: distance
n_components: bic
max_components: 8
reg_covar: 1.0e-6
max_iter: 500
n_init: 1
random_state: 0
n_samples_per_demo: 100
