# C3D marker recordings, one demonstration per file, see docs/data.md.
# path: a folder of .c3d files, labelled by manifest.csv (file,label) or by
# the first folder (therapist/, correct/, erroneous/).
name: c3d
path: ???
motion: elevation        # elevation (raises) or rotation (humeral rotation from the start)
marker_names: {}         # role -> label in the files, e.g. {RSHO: R_Shoulder}; Plug-in Gait names by default
side: auto               # auto: the wrist that travels further; or right / left
vertical_axis: z         # the lab's up axis, for the trunk tilt
strict: false            # true: raise the first file's error instead of dropping it
# preprocessing (psmkit.preprocessing.MarkerPreprocessing)
max_gap_s: 0.1
smoothing: savgol
smoothing_window_s: 0.1
smoothing_polyorder: 3
resample_hz: null
crop: true
onset_fraction: 0.05
rest_fraction: 0.25
repetition_prominence: 0.5
min_range_deg: 5.0
max_cut_off_deg: 25.0
min_crop_samples: 20
