# Dynamic-time-warping distance to the training demonstrations (plugins/dtw.py):
# reduce over them by nearest or mean; normalize z-scores each joint by the
# training spread first; window is a Sakoe-Chiba band [samples] (null: none);
# n_samples resamples every series to that many samples (null: as recorded).
name: dtw
reduce: nearest
normalize: false
window: null
n_samples: null
