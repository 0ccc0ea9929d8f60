"""Threshold rules that turn per-characteristic and instantaneous penalties into messages.

An evaluator reduces a demonstration to per-group penalties (one number per
characteristic group: ``direction``, ``range``, ``trunk_tilt``...) and
instantaneous penalties along the movement. A group is *flagged* when its
penalty exceeds its threshold; the threshold is learned from the training
demonstrations' own penalties (:func:`learn_thresholds`) or set in config.
Each flagged group becomes a :class:`Finding` (how far over its threshold,
which part of the movement, which joint, by how much), and :func:`message`
words it::

    direction of shoulder_flexion off in 40-70% of the movement
    range of motion: shoulder_abduction moved 25 degrees less than the therapist

Parts of the movement are fractions of the therapist's phase range: 0% is
where the training demonstrations start on average, 100% where they end.

Templates live in :data:`TEMPLATES`, keyed by group; a plugin that adds a
group may add a template (``str.format`` fields: ``group``, ``joint``,
``amount_deg``, ``amount_percent``, ``more_less``, ``part``); groups without one
get a generic message.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from psmkit.errors import ConfigError

__all__ = ["Finding", "TEMPLATES", "learn_thresholds", "flagged_interval", "message", "feedback"]


@dataclass(frozen=True)
class Finding:
    """One flagged characteristic.

    Attributes
    ----------
    group : str
        Characteristic group (``direction``, ``range``...).
    severity : float
        Penalty over threshold (> 1 when flagged).
    interval : (float, float) or None
        Part of the movement, as fractions of the therapist's phase range (may exceed [0, 1]).
    joint : str or None
        The joint whose deviation dominates.
    amount : float or None
        Signed deviation from the therapist: radians for angles, a fraction for ratios (``unit``).
    unit : str
        ``"rad"`` or ``"fraction"``.
    text : str or None
        The sentence itself, from the family that flagged it (may hold ``{part}``);
        None: a sentence from :data:`TEMPLATES`.
    """

    group: str
    severity: float
    interval: tuple[float, float] | None = None
    joint: str | None = None
    amount: float | None = None
    unit: str = "rad"
    text: str | None = None


#: Message templates by group.
TEMPLATES: dict[str, str] = {
    "position": "position of {joint} off by {amount_deg:.0f} degrees {part}",
    "direction": "direction of {joint} off {part}",
    "curvature": "path of {joint} bends differently {part}",
    "range": "range of motion: {joint} moved {amount_deg:.0f} degrees {more_less} than the therapist",
    "start": "start posture: {joint} {amount_deg:.0f} degrees {more_less} than the therapist's",
    "trunk_tilt": "trunk tilted {amount_deg:.0f} degrees {more_less} than the therapist {part}",
    "kinetic_energy": "speed {amount_percent:.0f}% {faster_slower} than the therapist {part}",
    "effort": "acceleration differs from the therapist {part}",
}


def learn_thresholds(
    training_penalties: Mapping[str, Sequence[float]],
    factor: float = 2.0,
    overrides: Mapping[str, float] | None = None,
    floor: float | None = None,
) -> dict[str, float]:
    """Per-group thresholds: ``factor`` times the largest training penalty of the group.

    Three training demonstrations can agree closely by chance; ``floor`` (a
    penalty level, e.g. ``ln(1 + 4)`` for a mean ``z`` of 4) keeps such a group
    from flagging every small deviation.

    Parameters
    ----------
    training_penalties : mapping of group to sequence of float
        Each training demonstration's group penalty, scored against the
        others (leave one out), so that it measures the therapist's own spread.
    factor : float
        How far above the therapist's worst repetition a penalty must lie to be flagged.
    overrides : mapping of group to float, optional
        Thresholds set in config; they replace the learned ones.
    floor : float, optional
        Smallest learned threshold.
    """
    if not factor > 0:
        raise ConfigError(f"threshold factor must be positive, got {factor}")
    thresholds = {}
    for group, values in training_penalties.items():
        values = np.asarray(values, dtype=float)
        worst = float(np.max(values)) if values.size else 0.0
        thresholds[group] = max(factor * max(worst, 1e-12), floor or 0.0)
    for group, value in (overrides or {}).items():
        if not value > 0:
            raise ConfigError(f"threshold of group {group!r} must be positive, got {value}")
        thresholds[group] = float(value)
    return thresholds


def flagged_interval(
    phase: np.ndarray, values: np.ndarray, low: float, high: float, fraction: float = 0.5
) -> tuple[float, float] | None:
    """The part of the movement around the peak of an instantaneous penalty.

    The contiguous run of ``values`` above ``fraction`` of their peak that holds
    the peak, as fractions of ``[low, high]`` (the therapist's phase range).
    None when the curve is empty or zero.
    """
    phase = np.asarray(phase, dtype=float)
    values = np.asarray(values, dtype=float)
    if phase.size == 0 or not np.any(values > 0) or high <= low:
        return None
    peak = int(np.argmax(values))
    above = values >= fraction * values[peak]
    start = peak
    while start > 0 and above[start - 1]:
        start -= 1
    stop = peak
    while stop < len(values) - 1 and above[stop + 1]:
        stop += 1
    width = high - low
    return float((phase[start] - low) / width), float((phase[stop] - low) / width)


def _part(interval: tuple[float, float] | None) -> str:
    if interval is None:
        return ""
    a, b = (100.0 * max(v, 0.0) for v in interval)
    a = 10.0 * math.floor(a / 10.0)
    b = max(10.0 * math.ceil(b / 10.0), a + 10.0)
    if a <= 0 and b >= 100:
        return "throughout the movement"
    if b > 100:
        return f"from {a:.0f}% of the movement to past the therapist's end"
    return f"in {a:.0f}-{b:.0f}% of the movement"


def message(finding: Finding) -> str:
    """The sentence for one finding: its own ``text``, or one of :data:`TEMPLATES`."""
    if finding.text is not None:
        return " ".join(finding.text.replace("{part}", _part(finding.interval)).split())
    amount = finding.amount if finding.amount is not None else 0.0
    fields = {
        "group": finding.group.replace("_", " "),
        "joint": finding.joint or "the arm",
        "amount_deg": abs(math.degrees(amount)) if finding.unit == "rad" else 0.0,
        "amount_percent": 100.0 * abs(amount) if finding.unit == "fraction" else 0.0,
        "more_less": "more" if amount > 0 else "less",
        "faster_slower": "faster" if amount > 0 else "slower",
        "part": _part(finding.interval),
    }
    template = TEMPLATES.get(finding.group)
    if template is None or (finding.amount is None and "amount" in template) or (
        finding.joint is None and "{joint}" in template
    ):
        template = "{group} differs from the therapist {part}"
    return " ".join(template.format(**fields).split())


def feedback(findings: Sequence[Finding], max_messages: int | None = 3) -> list[str]:
    """Messages for the flagged findings (severity > 1), worst first; a message that says what an
    earlier one said (two groups seeing one lean) is given once."""
    flagged = sorted((f for f in findings if f.severity > 1.0), key=lambda f: -f.severity)
    messages: list[str] = []
    said: set[str] = set()
    for finding in flagged:
        # the same sentence but for its numbers and where: the same finding seen by two groups
        core = re.sub(r"\d+", "#", message(replace(finding, interval=None)))
        if core in said:
            continue
        said.add(core)
        messages.append(message(finding))
    return messages if max_messages is None else messages[:max_messages]
