# The primary config of `psmkit train | evaluate | reproduce | replay | run`.
#
# Every group names a registered plugin with `name:` (never `_target_`); the
# other keys of a group are that plugin's options. `psmkit plugins` lists the
# names. Override from the command line, e.g.
#   psmkit train model=dmp evaluator=dtw dataset.exercise=scaption
#   psmkit train objectives=paper learner=uniform
#   psmkit run -m learner=consistency,uniform
defaults:
  - _self_
  - model: psm
  - objectives: table1
  - learner: trajectory_matching
  - evaluator: psm_penalty
  - constraints: none
  - dataset: synthetic
  - robot: arm4
  - experiment: default

# A saved model directory (read by `evaluate`, `reproduce` and `replay`; `train` and
# `run` write theirs into the run directory).
model_path: null

# `reproduce`: the dataset demonstration whose first and last pose are the
# start and the goal; `replay`: the one replayed.
demo_index: 0

# `replay`: the pace of the replay, 1 real time, 2 twice as fast, 0 as fast as possible.
speed: 1.0

# Run and sweep directories, set here only. Hydra does not change the working
# directory (hydra.job.chdir is false), so relative paths such as
# model_path=outputs/.../model resolve from where psmkit was started.
hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  # the terminal shows progress and results; the INFO log goes to the run directory's log file
  job_logging:
    handlers:
      console:
        level: WARNING
