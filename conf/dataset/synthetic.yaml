# The built-in demonstration set (plugins/synthetic.py): a therapist and several
# simulated people, each with their own body (posture offsets, plane of elevation,
# tempo, range), correct and erroneous executions of four shoulder exercises.
name: synthetic
exercise: lateral_raise  # shoulder_press, lateral_raise, forward_raise, scaption, or all
seed: 0
people: 6                # people besides the therapist (0: the therapist alone)
roles: [therapist, correct, erroneous]
errors: [reduced_range, trunk_lean, path_drift, bent_elbow, jerky, wrong_start]
sample_rate: 300.0       # Hz
