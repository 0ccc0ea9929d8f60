# The built-in demonstration set (plugins/synthetic.py): one exercise of the
# reference study, or "all" of shoulder_press, lateral_raise, forward_raise, scaption.
# Further options: roles (therapist, correct, erroneous), errors (reduced_range,
# trunk_lean, path_drift, bent_elbow, jerky, wrong_start), sample_rate [Hz].
name: synthetic
exercise: lateral_raise
seed: 0
