# Weights from the expert's consistency: each basis scaled by its leave-one-out
# spread over the training demonstrations, shrunk towards its group's mean
# spread (the default learner).
name: consistency
shrinkage: 0.5
