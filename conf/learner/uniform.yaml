# Uniform weights on bases normalised to the expert's mean value.
name: uniform
