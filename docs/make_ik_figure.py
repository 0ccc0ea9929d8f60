"""Draw the arm joint convention (docs/img/ik_convention.png) from psmkit's own kinematics.

Every pose is built with :func:`psmkit.kinematics.markers_from_angles` (the
forward kinematics the tests use) and read back with
:func:`psmkit.kinematics.arm_kinematics`; the legend prints the angles the IK
measures, so the figure cannot drift from the code.

Usage::

    python docs/make_ik_figure.py [output.png]
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from psmkit.kinematics import arm_kinematics, markers_from_angles  # noqa: E402

DEG = np.pi / 180.0
TRUNK = ("C7", "CLAV", "STRN", "T10")
#: Views: (horizontal, vertical) as lab-axis weights; lab x forward, y left, z up.
FRONT = (np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]))  # facing the subject
RIGHT_SIDE = (np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))  # from the subject's right
TOP = (np.array([0.0, -1.0, 0.0]), np.array([1.0, 0.0, 0.0]))  # from above, forward up the page


def pose(q: list[float]) -> dict[str, np.ndarray]:
    """Lab marker positions [m] of the right arm at angles ``q`` [deg]."""
    markers = markers_from_angles(
        np.asarray(q, dtype=float)[None] * DEG, side="right", body_position=(0, 0, 0)
    )
    return {name: values[0] for name, values in markers.items()}


def measured(markers: dict[str, np.ndarray]) -> str:
    q = arm_kinematics({k: v[None] for k, v in markers.items()}, side="right").q[0] / DEG
    return "IK: (" + ", ".join(f"{a:.0f}" for a in q + 0.0) + ")"


def project(view, point: np.ndarray) -> np.ndarray:
    return np.array([view[0] @ point, view[1] @ point])


def draw_trunk(ax, view, markers) -> None:
    ring = [project(view, markers[m]) for m in (*TRUNK, TRUNK[0])]
    ax.plot(*np.array(ring).T, color="0.7", lw=1)
    shoulders = np.array([project(view, markers["RSHO"]), project(view, markers["LSHO"])])
    ax.plot(*shoulders.T, color="0.7", lw=3, solid_capstyle="round")


def draw_arm(ax, view, markers, color, style="-", label=None) -> None:
    wrist = 0.5 * (markers["RWRA"] + markers["RWRB"])
    chain = np.array([project(view, p) for p in (markers["RSHO"], markers["RELB"], wrist)])
    ax.plot(*chain.T, style, color=color, lw=3, label=label, solid_capstyle="round")
    ax.plot(*chain[-1], "o", color=color, ms=5)


def arc(ax, view, centre, start, end, text, color, radius=0.09) -> None:
    """An arc from direction ``start`` to ``end`` (lab vectors) around ``centre``, labelled."""
    c = project(view, centre)
    a0 = np.arctan2(*(project(view, start)[::-1]))
    a1 = np.arctan2(*(project(view, end)[::-1]))
    sweep = (a1 - a0 + np.pi) % (2 * np.pi) - np.pi
    angles = a0 + np.linspace(0.0, sweep, 30)
    ax.plot(c[0] + radius * np.cos(angles), c[1] + radius * np.sin(angles), color=color, lw=1)
    mid = a0 + 0.5 * sweep
    ax.annotate(
        "", xy=(c[0] + radius * np.cos(a1), c[1] + radius * np.sin(a1)),
        xytext=(c[0] + radius * np.cos(a1 - 0.15 * np.sign(sweep)), c[1] + radius * np.sin(a1 - 0.15 * np.sign(sweep))),
        arrowprops={"arrowstyle": "->", "color": color, "lw": 1},
    )  # fmt: skip
    ax.text(c[0] + 1.45 * radius * np.cos(mid), c[1] + 1.45 * radius * np.sin(mid), text, color=color,
            fontsize=8, ha="center", va="center")  # fmt: skip


def axes_arrows(ax, view, origin, axes: dict[str, np.ndarray], length=0.12) -> None:
    o = project(view, origin)
    for name, (direction, color) in axes.items():
        tip = project(view, origin + length * direction)
        if np.linalg.norm(tip - o) < 1e-6:
            ax.plot(*o, marker="$\\odot$", color=color, ms=12)
            ax.text(
                o[0] + 0.02,
                o[1] - 0.03,
                f"{name} (out of page)",
                color=color,
                fontsize=7,
                weight="bold",
            )
            continue
        ax.annotate(
            "", xy=tip, xytext=o, arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.5}
        )
        ax.text(
            *(o + 1.2 * (tip - o)),
            name,
            color=color,
            fontsize=9,
            weight="bold",
            ha="center",
            va="center",
        )


def finish(ax, title, xlabel, ylabel, limits) -> None:
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(xlabel, fontsize=7)
    ax.set_ylabel(ylabel, fontsize=7)
    ax.set_xlim(*limits[0])
    ax.set_ylim(*limits[1])
    ax.set_aspect("equal")
    ax.tick_params(labelsize=6)
    ax.legend(fontsize=6.5, loc="lower right", frameon=False)


def main(output: Path) -> None:
    fig, axs = plt.subplots(2, 2, figsize=(11, 11))
    f, left, u = np.eye(3)
    right = -left
    neutral = pose([0, 0, 0, 90])
    shoulder = neutral["RSHO"]

    # (a) front view: the frame, abduction
    ax, view = axs[0, 0], FRONT
    draw_trunk(ax, view, neutral)
    draw_arm(ax, view, neutral, "0.6", "--", "neutral (0, 0, 0, 90): hanging, forearm forward")
    abducted = pose([60, 0, 0, 90])
    draw_arm(ax, view, abducted, "tab:orange", label=f"q1 = 60 abduction   {measured(abducted)}")
    arc(ax, view, shoulder, -u, abducted["RELB"] - shoulder, "q1", "tab:orange")
    axes_arrows(
        ax,
        view,
        shoulder + np.array([0, 0.0, 0.12]),
        {"L": (right, "tab:green"), "u": (u, "tab:blue"), "f": (f, "tab:red")},
    )
    finish(ax, "(a) front view: thorax frame of a right arm (L to the right),\nabduction q1 = atan2(d.L, -d.u)",
           "lab y [m] (subject's left)", "lab z [m]", ((-0.75, 0.35), (-0.25, 0.95)))  # fmt: skip

    # (b) view from the right: flexion, extension, elbow
    ax, view = axs[0, 1], RIGHT_SIDE
    draw_trunk(ax, view, neutral)
    draw_arm(ax, view, neutral, "0.6", "--", "neutral")
    flexed = pose([0, 45, 0, 90])
    extended = pose([0, -40, 0, 30])
    draw_arm(ax, view, flexed, "tab:orange", label=f"q2 = 45 flexion   {measured(flexed)}")
    draw_arm(
        ax,
        view,
        extended,
        "tab:purple",
        label=f"q2 = -40 extension, q4 = 30   {measured(extended)}",
    )
    arc(ax, view, shoulder, -u, flexed["RELB"] - shoulder, "+q2", "tab:orange")
    arc(ax, view, shoulder, -u, extended["RELB"] - shoulder, "-q2", "tab:purple", radius=0.13)
    elbow = flexed["RELB"]
    wrist = 0.5 * (flexed["RWRA"] + flexed["RWRB"])
    arc(ax, view, elbow, elbow - shoulder, wrist - elbow, "q4", "tab:orange", radius=0.07)
    axes_arrows(
        ax, view, shoulder + np.array([0, 0, 0.12]), {"f": (f, "tab:red"), "u": (u, "tab:blue")}
    )
    finish(ax, "(b) from the subject's right:\nflexion q2 = asin(d.f), elbow q4 = acos(d.w)",
           "lab x [m] (forward)", "lab z [m]", ((-0.5, 0.6), (-0.25, 0.75)))  # fmt: skip

    # (c) from above, arm hanging: humeral rotation
    ax, view = axs[1, 0], TOP
    draw_trunk(ax, view, neutral)
    draw_arm(ax, view, neutral, "0.6", "--", "neutral: forearm forward, q3 = 0")
    internal = pose([0, 0, 60, 90])
    external = pose([0, 0, -45, 90])
    draw_arm(
        ax,
        view,
        internal,
        "tab:orange",
        label=f"q3 = 60 internal (to the belly)   {measured(internal)}",
    )
    draw_arm(ax, view, external, "tab:purple", label=f"q3 = -45 external   {measured(external)}")
    elbow = neutral["RELB"]
    for markers, text, color, radius in (
        (internal, "+q3", "tab:orange", 0.1),
        (external, "-q3", "tab:purple", 0.14),
    ):
        arc(
            ax,
            view,
            elbow,
            f,
            0.5 * (markers["RWRA"] + markers["RWRB"]) - elbow,
            text,
            color,
            radius,
        )
    finish(ax, "(c) from above, arm hanging (d into the page):\nhumeral rotation q3 about d, internal +",
           "lab -y [m] (subject's right)", "lab x [m] (forward)", ((-0.3, 0.55), (-0.4, 0.45)))  # fmt: skip

    # (d) from the right, arm abducted 90: rotation measured from the rotated forward axis
    ax, view = axs[1, 1], RIGHT_SIDE
    draw_trunk(ax, view, neutral)
    forward = pose([90, 0, 0, 90])
    up = pose([90, 0, -80, 90])
    down = pose([90, 0, 60, 90])
    draw_arm(
        ax, view, forward, "0.6", "--", f"q1 = 90, forearm forward: q3 = 0   {measured(forward)}"
    )
    draw_arm(ax, view, up, "tab:purple", label=f"q3 = -80 external (forearm up)   {measured(up)}")
    draw_arm(
        ax, view, down, "tab:orange", label=f"q3 = 60 internal (forearm down)   {measured(down)}"
    )
    elbow = forward["RELB"]
    for markers, text, color, radius in (
        (down, "+q3", "tab:orange", 0.1),
        (up, "-q3", "tab:purple", 0.14),
    ):
        arc(
            ax,
            view,
            elbow,
            f,
            0.5 * (markers["RWRA"] + markers["RWRB"]) - elbow,
            text,
            color,
            radius,
        )
    finish(ax, "(d) from the right, arm abducted 90 (towards you):\nq3 measured from the rotated forward axis R_f(q1) R_L(q2) f",
           "lab x [m] (forward)", "lab z [m]", ((-0.45, 0.55), (-0.05, 0.95)))  # fmt: skip

    fig.suptitle(
        "psmkit arm joint convention, right arm, angles in degrees:\n"
        "q = (shoulder_abduction, shoulder_flexion, shoulder_int_rotation, elbow_flexion); "
        "a left arm reads the same on its mirrored frame (L to the left)",
        fontsize=10,
    )
    fig.tight_layout()
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=100)
    print(f"wrote {output}")


if __name__ == "__main__":
    main(
        Path(sys.argv[1])
        if len(sys.argv) > 1
        else Path(__file__).with_name("img") / "ik_convention.png"
    )
