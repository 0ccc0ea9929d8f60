# The PSM penalty (plugins/psm/penalty.py): weighted basis deviations of a
# demonstration from the therapist's, per characteristic and along the
# movement, with feedback. The plugin's defaults are the combination that
# graded best on the built-in set and on the UI-PRMD sample (docs/evaluation.md);
# psmkit.DEFAULTS["evaluator"] names the plugin only, so they are listed here as
# comments. Override any of them, e.g. evaluator.mode=ratio evaluator.domain=own
# evaluator.aggregation=sum for the published eq. 20.
name: psm_penalty
# mode: deviation            # or ratio (published w^T J^e / w^T J^m, own domain, sum)
# domain: union              # or own: the demonstration's own phase range only
# aggregation: log_mean      # sum_g ln(1 + mean_b z_b); or log_groups, sum
# weights: consistency       # z_b = J_b / (spread_factor spread_b); or model (learned weights)
# groups: [position, direction, curvature, trunk_tilt, range, acceleration_profile]
# families: [trunk_tilt, acceleration_profile, range_of_motion, start_posture]
# reference: expert          # desired values of the model's bases: training mean, or model
# shrinkage: 0.5             # spreads pulled halfway to their group's mean spread
# spread_factor: 4.0         # strangers vary about twice the therapist (4x in J)
# range_tolerance: 0.05      # range-of-motion spread floor, fraction of the therapist's range
# tolerances: {trunk_tilt: 1.0}   # spread floors [deg] for angle characteristics
# threshold_factor: 2.0      # flag a group above 2x the therapist's worst repetition ...
# flag_z: 4.0                # ... and above ln(1 + 4)
# feedback_groups: null      # groups that may give messages (default: groups + start)
# curve_points: 101
# max_messages: 3
