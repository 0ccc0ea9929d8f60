# @package _global_
# The main job, `psmkit run`: for each exercise,
#  experiment 1 (reproduction): train the configured model and the baselines on
#    the therapist's demonstrations, reproduce every held-out correct
#    demonstration from its start to its goal (RMSE in normalised time, DTW),
#    then again under the phase-velocity limit and the robot's limits;
#  experiment 2 (evaluation): grade the correct and erroneous executions with
#    the model's evaluator and the baseline evaluators (log penalties, AUROC).
experiment:
  name: default
  # null: every exercise the dataset offers (the built-in set's four, the UI-PRMD
  # movements found, or the exercises the demonstrations name in metadata)
  exercises: null
  # labels graded against each other: the first is "correct", the second "erroneous"
  negative_label: correct
  positive_label: erroneous
  save_models: true
  figures: true
  # the feedback figure explains the worst erroneous execution whose metadata match
  # this (the built-in set labels its errors; null: the worst erroneous execution)
  feedback_example: {error: trunk_lean}
  reproduction:
    baselines: [dmp, gmm]
    # correct demonstrations reproduced per exercise (null: all of them)
    held_out: null
    # how many of them are reproduced again under each limit
    constrained_held_out: 3
    # each entry: a label for the tables, and the constraint set reproduced under
    limits:
      velocity_limit:
        name: phase_velocity_limit
        v_max: 1.4142135623730951
      robot_limits:
        name: robot_limits
        robot: ${robot}
  evaluation:
    baselines: [gmm_likelihood, dtw]
