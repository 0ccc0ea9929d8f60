# Weights from the expert's consistency: each basis scaled by its leave-one-out
# spread over the training demonstrations, shrunk halfway (shrinkage: 0.5) to
# its group's mean spread (the default learner).
name: consistency
