# The five basis-objective families of the reference set, desired values from
# the expert (the mean training characteristic as a function of the phase).
# The same as psmkit.DEFAULTS["objectives"].
- {name: effort, desired: expert}
- {name: kinetic_energy, desired: expert}
- {name: discomfort, desired: expert}
- {name: direction, desired: expert}
- {name: curvature, desired: expert}
