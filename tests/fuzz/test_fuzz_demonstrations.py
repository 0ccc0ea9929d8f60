"""Fuzz: Demonstration construction, then training and grading on what it accepts.

Arrays of any shape, dtype and values (NaN, infinities, huge, unsorted
time, degrees, milliseconds), joint names of any kind. A demonstration that
is accepted is trained on with the fast ``dmp`` model and the ``dtw``
evaluator (three slightly shifted copies), graded and reproduced.
"""

from __future__ import annotations

import numpy as np
from conftest import run_case
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import psmkit

REGISTRY = psmkit.load_registry(autoload=False)

_floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
_plain = st.floats(-7.0, 7.0, allow_nan=False, width=64)


@st.composite
def plausible_inputs(draw: st.DrawFn) -> dict:
    """Close to a real demonstration: what training and grading get to see."""
    samples = draw(st.integers(10, 40))
    joints = draw(st.integers(1, 4))
    rate = draw(st.sampled_from([10.0, 100.0, 1000.0]))
    t = np.arange(samples) / rate
    start = draw(hnp.arrays(np.float64, joints, elements=_plain))
    goal = draw(hnp.arrays(np.float64, joints, elements=_plain))
    s = np.linspace(0.0, 1.0, samples)[:, None]
    q = start + (goal - start) * (3 * s**2 - 2 * s**3)
    q = q + draw(hnp.arrays(np.float64, q.shape, elements=st.floats(-0.05, 0.05)))
    if draw(st.booleans()):  # a spike, a flat joint or a wrong unit
        q[draw(st.integers(0, samples - 1)), draw(st.integers(0, joints - 1))] = draw(_floats)
    return {"t": t, "q": q, "joint_names": tuple(f"j{i}" for i in range(joints)), "signals": {}}


@st.composite
def arbitrary_inputs(draw: st.DrawFn) -> dict:
    """Anything: shapes, dtypes, values and names that do not fit together."""
    samples = draw(st.integers(0, 40))
    joints = draw(st.integers(0, 4))
    if draw(st.booleans()):
        rate = draw(st.sampled_from([0.5, 10.0, 100.0, 1000.0, 1e-3]))
        t = np.arange(samples) / rate + draw(st.sampled_from([0.0, 5.0, 1e9]))
    else:
        t = draw(hnp.arrays(np.float64, samples, elements=_floats))
    dtype = draw(st.sampled_from([np.float64, np.int64, np.bool_, np.complex128, np.float32]))
    if dtype in (np.float64, np.float32):
        q = draw(hnp.arrays(dtype, (samples, joints), elements=st.floats(allow_nan=True, allow_infinity=True, width=32)))
    else:
        q = draw(hnp.arrays(dtype, (samples, joints)))
    names = draw(
        st.one_of(
            st.just(tuple(f"j{i}" for i in range(joints))),
            st.lists(st.text(max_size=4), max_size=5).map(tuple),
            st.text(max_size=5),
            st.lists(st.integers(), max_size=5),
        )
    )
    signals = {}
    if draw(st.booleans()):
        size = draw(st.sampled_from([samples, samples + 1]))
        signals["trunk_tilt"] = draw(hnp.arrays(np.float64, size, elements=_floats))
    return {"t": t, "q": q, "joint_names": names, "signals": signals}


demonstration_inputs = st.one_of(plausible_inputs(), plausible_inputs(), arbitrary_inputs())


def _train_grade_reproduce(demo: psmkit.Demonstration) -> None:
    training = [
        demo.with_(q=demo.q + 0.01 * k, label="therapist", name=f"copy_{k}") for k in range(3)
    ]
    trained = psmkit.train(training, {"name": "dmp"}, evaluator="dtw", registry=REGISTRY)
    scores = psmkit.evaluate(trained, [demo])
    assert np.isfinite(scores[0].penalty)
    trajectory = psmkit.reproduce(trained, demo.q[0], demo.q[-1])
    assert np.all(np.isfinite(trajectory.q))


@given(inputs=demonstration_inputs)
def test_demonstrations_train_and_grade_or_refuse(inputs):
    def case():
        demo = psmkit.Demonstration(**inputs, name="fuzz")
        _train_grade_reproduce(demo)

    run_case("demonstration", case)
