"""The phase transform: principal axes, sign, cut points, monotone repair and what is refused."""

from __future__ import annotations

import numpy as np
import pytest

import psmkit
from psmkit.phase import PhaseTransform, principal_axes

JOINTS = ("shoulder_abduction", "shoulder_flexion", "elbow_flexion")
DIRECTION = np.array([1.0, 0.5, -0.3]) / np.linalg.norm([1.0, 0.5, -0.3])


def min_jerk(s):
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def demo(name, progress, lateral=0.05, t=None, sign=1.0):
    """A movement along DIRECTION (progress: phase samples) plus a small lateral bulge."""
    t = np.linspace(0.0, 1.5, progress.size) if t is None else t
    bulge = lateral * np.sin(np.pi * np.clip(progress, 0, 1))
    normal = np.array([0.0, 0.3, 0.5])
    q = 0.2 + sign * np.outer(progress, DIRECTION) + np.outer(bulge, normal)
    return psmkit.Demonstration(t=t, q=q, joint_names=JOINTS, name=name, label="therapist")


@pytest.fixture
def demos():
    s = np.linspace(0.0, 1.0, 150)
    return [demo(f"train_{k}", (0.9 + 0.1 * k) * min_jerk(s), lateral=0.03 * (k + 1)) for k in range(3)]


def test_axes_are_orthonormal_and_ordered_with_a_phase_that_increases(demos):
    axes = principal_axes(demos)
    np.testing.assert_allclose(axes.T @ axes, np.eye(3), atol=1e-12)
    # the first axis is the movement direction, up to the lateral bulge
    assert abs(axes[:, 0] @ DIRECTION) > 0.99
    assert axes[:, 0] @ DIRECTION > 0
    stacked = np.vstack([d.q_smooth for d in demos]) @ axes
    variances = stacked.var(axis=0)
    assert variances[0] > variances[1] > variances[2]
    for d in demos:
        x = d.q_smooth @ axes[:, 0]
        assert x[-1] - x[0] > 0.8


def test_sign_follows_the_motion_when_it_runs_backwards_along_the_axis():
    s = np.linspace(0.0, 1.0, 150)
    backwards = [demo(f"back_{k}", (1 + 0.1 * k) * min_jerk(s), sign=-1.0) for k in range(3)]
    transform = PhaseTransform.fit(backwards)
    assert transform.V[:, 0] @ DIRECTION < -0.99
    for d in backwards:
        profile = transform.profile(d)
        assert profile.x[-1] - profile.x[0] > 0.9


def test_cut_points_span_every_demonstration(demos):
    transform = PhaseTransform.fit(demos, n_cut_points=6)
    profiles = [transform.profile(d) for d in demos]
    assert transform.cut_points.shape == (6,) and transform.n_segments == 5
    assert np.all(np.diff(transform.cut_points) > 0)
    assert transform.cut_points[0] == pytest.approx(min(p.x[0] for p in profiles))
    assert transform.cut_points[-1] == pytest.approx(max(p.x[-1] for p in profiles))
    # the longest demonstration (scale 1.1) sets the upper end: about 0.2 rad past the shortest
    spans = [p.x_range for p in profiles]
    assert spans[2][1] - spans[0][1] == pytest.approx(0.2, abs=0.03)


def test_round_trips(demos):
    transform = PhaseTransform.fit(demos)
    q = demos[0].q
    np.testing.assert_allclose(transform.from_phase(transform.to_phase(q)), q, atol=1e-12)
    np.testing.assert_allclose(transform.phase(q), transform.to_phase(q)[:, 0])
    restored = PhaseTransform.from_data(transform.to_data())
    np.testing.assert_array_equal(restored.V, transform.V)
    np.testing.assert_array_equal(restored.cut_points, transform.cut_points)
    assert (restored.max_reversal, restored.rest_fraction, restored.min_alignment) == (0.25, 0.02, 0.5)
    old = {**transform.to_data(), "thresholds": np.array([0.1, 0.03])}  # a 0.1 model's two thresholds
    assert (PhaseTransform.from_data(old).max_reversal, PhaseTransform.from_data(old).rest_fraction) == (0.25, 0.03)


def test_rest_at_the_ends_is_trimmed(demos):
    transform = PhaseTransform.fit(demos)
    s = np.clip(np.linspace(-0.25, 1.25, 300), 0.0, 1.0)  # 0.375 s of rest at each end
    resting = demo("resting", min_jerk(s), t=np.linspace(0.0, 2.25, 300))
    profile = transform.profile(resting)
    assert 0.3 < resting.t[profile.start] < 0.55
    assert 1.7 < resting.t[profile.stop - 1] < 1.95
    assert profile.backward_fraction == 0.0


def small_and_large_reversals():
    t = np.linspace(0.0, 2.0, 400)
    # x = t/2 + a sin(2 pi f t): goes backwards where 2 pi f a cos(...) < -1/2
    small = 0.5 * t + 0.5 * 1.03 / (2 * np.pi * 3) * np.sin(2 * np.pi * 3 * t)
    large = 0.5 * t + 0.5 * 2.0 / (2 * np.pi * 3) * np.sin(2 * np.pi * 3 * t)
    return t, small, large


def test_small_reversals_are_repaired_into_a_monotone_envelope(demos):
    transform = PhaseTransform.fit(demos)
    t, small, _ = small_and_large_reversals()
    wobbly = demo("wobbly", small, t=t)
    assert np.any(np.diff(transform.phase(wobbly.q_smooth)) < 0)
    fraction = transform.backward_fraction(wobbly)
    assert 0.0 < fraction < 0.1
    profile = transform.profile(wobbly)
    assert profile.backward_fraction == pytest.approx(fraction)
    assert np.all(np.diff(profile.x) >= 0)
    assert np.all(profile.xdot >= 0)
    assert profile.q_phase.shape == (profile.stop - profile.start, 3)
    np.testing.assert_array_equal(profile.q_phase[:, 0], profile.x)


def test_noisy_reversals_on_a_third_of_the_samples_are_repaired_not_refused(demos):
    """Many samples going backwards by a little (noise, wobble) is not another movement."""
    transform = PhaseTransform.fit(demos)
    t, _, large = small_and_large_reversals()
    wobbly = demo("wobbly_7", large, t=t)
    fraction = transform.backward_fraction(wobbly)
    assert 0.25 < fraction < 0.4  # arccos(1/2) / pi = 1/3 of the time, less what smoothing removes
    assert transform.reversal(wobbly) < 0.1
    profile = transform.profile(wobbly)
    assert profile.backward_fraction == pytest.approx(fraction)
    assert np.all(np.diff(profile.x) >= 0)
    # the least-squares monotone fit stays within the wobble, unlike a running maximum
    raw = transform.phase(wobbly.q_smooth[profile.start : profile.stop])
    assert np.max(np.abs(profile.x - raw)) < np.max(np.maximum.accumulate(raw) - raw)
    assert PhaseTransform.fit([*demos, wobbly]).n_segments == 5


def test_a_correct_repetition_with_fifteen_percent_noisy_reversals_is_kept(demos):
    transform = PhaseTransform.fit(demos)
    s = np.linspace(0.0, 1.0, 300)
    rng = np.random.default_rng(3)
    noisy = demo("noisy", min_jerk(s) + 0.004 * rng.standard_normal(s.size)).with_(smoothing_window_s=0.02)
    assert transform.backward_fraction(noisy) >= 0.15
    profile = transform.profile(noisy)
    assert profile.x_range[1] - profile.x_range[0] > 0.9
    PhaseTransform.fit([*demos, noisy])


def test_two_repetitions_are_refused_naming_the_demonstration_and_the_fall(demos):
    """A lowering after the last rise is trimmed as rest; a fall between two rises is refused."""
    transform = PhaseTransform.fit(demos)
    s = np.linspace(0.0, 1.0, 400)
    triangle = np.minimum(4 * s % 2, 2 - 4 * s % 2)  # up, down, up, down
    up_and_down = demo("up_and_down_3", min_jerk(triangle), t=np.linspace(0.0, 3.0, s.size))
    once = demo("once", min_jerk(np.minimum(2 * s, 2 - 2 * s)))
    assert transform.profile(once).x_range[1] > 0.95 and transform.reversal(once) == 0.0
    with pytest.raises(
        psmkit.PhaseMonotonicityError,
        match=r"demonstration 'up_and_down_3': the phase falls back by 100% of its range after rising "
        r"\(allowed: 25%\); crop it to one repetition",
    ):
        transform.profile(up_and_down)
    with pytest.raises(psmkit.PhaseMonotonicityError, match="'up_and_down_3'"):
        PhaseTransform.fit([*demos, up_and_down])
    lenient = transform.profile(up_and_down, strict=False)  # grading: profiled, phase made monotone
    assert lenient.reversal == pytest.approx(1.0, abs=0.02) and np.all(np.diff(lenient.x) >= 0)


def test_another_exercise_or_a_reversed_one_among_the_training_set_is_refused(demos):
    s = np.linspace(0.0, 1.0, 150)
    other = psmkit.Demonstration(
        t=np.linspace(0.0, 1.5, s.size), q=0.2 + np.outer(min_jerk(s), [0.1, -0.4, -0.9]),
        joint_names=JOINTS, name="other_exercise", label="therapist",
    )
    with pytest.raises(
        psmkit.PhaseMonotonicityError,
        match=r"'other_exercise': its displacement makes \d+ deg with the main axis of the training "
        r"demonstrations \(cosine -?0\.\d\d, allowed down to 0\.50\); is it the same exercise",
    ):
        PhaseTransform.fit([*demos, other])
    reversed_ = demo("reversed", 1.0 - min_jerk(s))
    with pytest.raises(psmkit.PhaseMonotonicityError, match=r"'reversed': .* runs against the training demonstrations' main axis"):
        PhaseTransform.fit([*demos, *demos[:2], reversed_])


def test_a_demonstration_against_the_motion_and_bad_options(demos):
    transform = PhaseTransform.fit(demos)
    s = np.linspace(0.0, 1.0, 150)
    ramp_back = demo("ramp_back", s, sign=-1.0, lateral=0.0)  # the smoothing is exact on a ramp
    with pytest.raises(
        psmkit.PhaseMonotonicityError, match=r"'ramp_back': the phase never increases \(peak phase speed -0.667 rad/s\)"
    ):
        transform.profile(ramp_back)
    against = demo("against", min_jerk(s), sign=-1.0, lateral=0.0)
    with pytest.raises(psmkit.PhaseMonotonicityError, match=r"'against': (the phase never increases|its displacement makes 1[78]\d deg)"):
        transform.profile(against)
    with pytest.raises(psmkit.ConfigError, match="n_cut_points must be at least 2"):
        PhaseTransform.fit(demos, n_cut_points=1)
    with pytest.raises(psmkit.ConfigError, match=r"max_reversal is a fraction of the phase range in \(0, 1\], got 1.5"):
        PhaseTransform.fit(demos, max_reversal=1.5)
    with pytest.raises(psmkit.ConfigError, match=r"min_alignment is a cosine in \[-1, 1\), got 2"):
        PhaseTransform.fit(demos, min_alignment=2)


def test_too_short_a_movement_is_refused(demos):
    transform = PhaseTransform.fit(demos)
    s = np.clip(np.linspace(-50.0, 50.0, 200), 0.0, 1.0)  # 2 of 200 samples move
    blip = demo("blip", min_jerk(s)).with_(smoothing_window_s=0.01)  # the shortest window, 5 samples
    with pytest.raises(psmkit.TooFewSamplesError, match=r"'blip': only \d samples move in phase; at least 8"):
        transform.profile(blip)
