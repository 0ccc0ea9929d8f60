# @package _global_
# The main job, `psmkit run`: for each exercise, train on the therapist's
# demonstrations, grade the correct and erroneous ones, and report the AUROC
# of correct vs erroneous. `exercises: null` grades every exercise the dataset
# yields in one load (grouped by the demonstrations' metadata "exercise").
experiment:
  name: default
  exercises: [shoulder_press, lateral_raise, forward_raise, scaption]
  # labels graded against each other: the first is "correct", the second "erroneous"
  negative_label: correct
  positive_label: erroneous
  save_models: true
