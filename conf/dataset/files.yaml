# Your own joint trajectories, one CSV or NPZ file per demonstration, see docs/data.md.
# path: the folder; labels from manifest.csv (file,label) or the first folder
# (therapist/, correct/, erroneous/).
name: files
path: ???
units: rad               # rad or deg, for the joint columns and the declared signals
sample_rate: null        # Hz, for files without a time column t
signals: []              # auxiliary signal columns, e.g. [trunk_tilt]
strict: false            # true: raise the first bad file's error instead of dropping it
