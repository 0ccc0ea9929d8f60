# UI-PRMD Vicon marker positions (shoulder exercises), see docs/data.md.
# root: the unpacked dataset folder holding "Segmented Movements/" and
# "Incorrect Segmented Movements/" (get the data from its publisher).
name: uiprmd
root: ???
movement: m07            # m07 lateral raise, m08 extension, m09 rotation, m10 scaption
subjects: null           # list of subject numbers; null: all found
episodes: null           # list of episode numbers; null: all found
include: [correct, incorrect]
therapist_subject: null  # whose correct episodes train; null: the lowest subject loaded
therapist_count: 3       # the first kept correct episodes of that subject, by episode number
side: auto               # auto: the wrist that travels further; or right / left
sample_rate: 100.0       # Hz
strict: false            # true: raise the first episode's error instead of dropping it
# preprocessing (psmkit.preprocessing.MarkerPreprocessing)
max_gap_s: 0.1           # longest arm-marker gap filled by interpolation [s]
smoothing: savgol        # savgol or none, on marker positions
smoothing_window_s: 0.1
smoothing_polyorder: 3
resample_hz: null        # null keeps 100 Hz
crop: true               # crop the concentric phase (onset to the first peak)
onset_fraction: 0.05     # onset/arrival: speed below this fraction of the peak speed
rest_fraction: 0.25      # ... and within this fraction of the rise from rest / the top
repetition_prominence: 0.5
min_range_deg: 5.0       # refuse crops whose main motion changes less [deg]
max_cut_off_deg: 25.0    # refuse recordings that start moving this far above rest [deg]; null keeps all
min_crop_samples: 20
