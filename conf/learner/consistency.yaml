# Weights from the expert's consistency: each basis scaled by its leave-one-out
# spread over the training demonstrations, shrunk towards its group's mean
# spread (the default scale of trajectory_matching, the default learner; and the
# weights psm_penalty grades with).
name: consistency
shrinkage: 0.5
