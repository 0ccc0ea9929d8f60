# The PSM penalty: weighted basis deviations of a demonstration from the
# learned objective, per characteristic and along the movement, with feedback.
name: psm_penalty
