# The PSM penalty (plugins/psm/penalty.py): weighted basis deviations of a
# demonstration from the reference, per characteristic group and along the
# movement, with feedback. Every option is a key here (null: the default that
# depends on `progress`); docs/evaluation.md gives the measurements behind them.
name: psm_penalty
progress: anatomical     # anatomical (the main humerothoracic angle) or phase (the PSM's)
motion: auto             # the exercise's main motion: auto, elevation or rotation
n_segments: 5            # segments of the anatomical progress
cohort: auto             # leave one person out for the spreads when 3 or more people train it
tolerance_scale: 1.0     # factor on every family's tolerance (how much correct people differ)
mode: deviation          # or ratio (the published w^T J^e / w^T J^m; progress: phase, own, sum)
domain: union            # or own: the demonstration's own progress range only
aggregation: log_mean    # sum_g ln(1 + mean_b z_b); or log_groups, sum
weights: consistency     # z_b = J_b / spread_b; or model (learned weights; progress: phase)
groups: null             # the groups the total sums (null: the default of the progress)
families: null           # the evaluation-only families (null: the default of the progress)
reference: expert        # desired values of the model's bases: training mean, or model
shrinkage: 0.5           # spreads pulled halfway to their group's mean spread
spread_factor: null      # factor on the training spread (null: 1 anatomical, 4 phase)
range_tolerance: 0.05    # (phase) range-of-motion spread floor, fraction of the therapist's range
tolerances: null         # (anatomical) tolerance overrides by group [deg; fraction for range]
                         # (phase, null: {trunk_tilt: 1}) spread floors [deg]
threshold_factor: 2.0    # flag a group above 2x the training set's worst repetition ...
flag_z: 4.0              # ... and above ln(1 + 4)
feedback_groups: null    # groups that may give messages (null: the summed groups)
thresholds: null         # fixed thresholds by group, replacing the learned ones
curve_points: 101        # points of the instantaneous penalty curves
max_messages: 3
