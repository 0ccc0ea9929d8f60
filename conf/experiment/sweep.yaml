# @package _global_
# A sweep of the main job over the PSM's structure and the weight learner, on
# the quick preset. Run it with a launcher (see docs/sweeps.md):
#   psmkit run -m experiment=sweep hydra/launcher=joblib     # locally, in parallel
#   psmkit summarize multirun/<date>/<time>                  # one table and figure
defaults:
  - quick

experiment:
  name: sweep

hydra:
  sweeper:
    params:
      model.n_cut_points: 4,6,8
      model.order: 3,4
      learner: uniform,consistency
