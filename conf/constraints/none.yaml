# No constraint sets beyond the model's own structural constraints.
[]
