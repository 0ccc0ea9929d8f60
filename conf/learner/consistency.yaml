# Weights from the expert's consistency: each basis scaled by its leave-one-out
# spread over the training demonstrations (the default).
name: consistency
