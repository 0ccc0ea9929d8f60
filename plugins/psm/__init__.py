"""The Phase Space Model: fitting, objectives, the two-stage QP plan and reproduction.

A PSM represents a motion in eigenvector coordinates ``q' = q @ V`` as a
function of the phase ``x = q'_1``: the lateral coordinates are piecewise
polynomials of x (``order`` coefficients per segment, C2 at interior cut
points), the phase acceleration ``u(x)`` is piecewise linear, and the
kinetic energy ``xdot^2(x)`` follows from it. For given basis weights, start
and goal, the optimal PSM is one QP (see :mod:`psmkit.convex`); the
closed-loop controller

    qdd = V (qdd_hat(x) + P (q_hat(x) - q') + D (qd_hat(x) - qd'))

is evaluated at the *measured* phase, so a pushed or paused arm resumes
without re-indexing time. Once the phase reaches the goal, a critically
damped PD on the goal pose brings the arm to rest there.

Options (``conf/model/psm.yaml``)
---------------------------------
n_cut_points : int, default 6 (5 segments)
order : int, default 4 (cubic lateral polynomials)
stiffness, damping : float, default 100 and 20 (P and D per axis)
control_rate : float, default 1000 Hz
positivity_points : int, default 40 per segment (``xdot^2 >= min_energy`` checked there)
solver : "proxqp" (default), "proxqp_cvxpy", "osqp" or "clarabel"
    ``plan`` solves "proxqp" QPs with proxsuite directly (:mod:`psmkit_plugins.psm.fastqp`),
    the others through CVXPY ("proxqp_cvxpy": the same ProxQP there, the reference).
min_energy : float, default 1e-4 rad^2/s^2 (the eps of ``xdot^2 >= eps``)
map_timing_targets : bool, default True
    Map the expert timing targets onto each reproduction's phase range: a
    goal short of (or past) the training range gets the same motion over a
    shorter (longer) range in the same time, ``xdot^2 -> xdot^2 / k^2`` and
    ``u -> u / k`` at the matching phase ``x_0 + k (x - x_start)``.
anchor_path : bool, default True
    Move the expert path targets (position and direction with desired
    "expert") onto each reproduction's own start and goal
    (:meth:`~psmkit_plugins.psm.space.PSMSpace.with_path_anchors`).
timing_targets : "progress" (default) or "phase"
    Where the expert timing targets (effort and kinetic energy with desired
    "expert") come from: the training demonstrations' mean progress in
    normalised time (:func:`~psmkit_plugins.psm.progress.mean_progress`), laid
    over their phase range in their mean duration; or the mean of their own
    ``xdot^2(x)`` and ``u(x)`` at equal phase.
timing_blend : float, default 0.05
    Blend the timing targets onto the plan's own start and goal speed (at rest
    unless given) over this fraction of the phase range at each end
    (:meth:`~psmkit_plugins.psm.space.PSMSpace.with_timing_ends`); 0 leaves them as learned.
max_reversal : float, default 0.25
    A training demonstration whose phase falls back by more than this fraction
    of its range is refused (a raise and its lowering; noise never is).
min_alignment : float, default 0.5
    A training demonstration whose displacement makes a cosine below this with
    the main axis is refused (another exercise, or reversed).

Modules, one job each
---------------------
``space``       the parameter layout and the characteristics as linear maps
``expert``      a demonstration's characteristics as smooth functions of its phase
``progress``    the demonstrations' mean progress in normalised time (the timing targets)
``model``       :class:`PhaseSpaceModel`: fitting, objectives, the two-stage QP plan, reproduction
``rows``        constraint rows of the QPs: fixing a block, locating and explaining violations
``plan``        :class:`PSMPlan`, the optimal PSM of one context
``controller``  :class:`PSMController` (and its NumPy reference) and :func:`rollout`
``weights``     :class:`PSMWeightProblem`, the inverse-optimal-control problem
``fastqp``      :class:`FastQP`, the inner QP re-solved without CVXPY
``penalty``     the evaluator ``psm_penalty``
"""

from __future__ import annotations

from typing import Any

from psmkit_plugins.psm.controller import PSMController, ReferencePSMController, rollout
from psmkit_plugins.psm.fastqp import FastQP
from psmkit_plugins.psm.model import PhaseSpaceModel
from psmkit_plugins.psm.penalty import PSMPenalty
from psmkit_plugins.psm.plan import PSMPlan
from psmkit_plugins.psm.space import PSMSpace
from psmkit_plugins.psm.weights import PSMWeightProblem

__all__ = [
    "PhaseSpaceModel",
    "PSMPlan",
    "PSMController",
    "ReferencePSMController",
    "rollout",
    "PSMSpace",
    "PSMWeightProblem",
    "FastQP",
    "PSMPenalty",
    "register",
]


def register(registry: Any) -> None:
    """Register the psm model and its evaluator ``psm_penalty``."""
    registry.add_model(PhaseSpaceModel)
    registry.add_evaluator(PSMPenalty)
