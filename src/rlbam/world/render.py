"""Top-down picture of a social scene: the robot, Hall's proxemic zones, the persons and their
cues, joint attention on the object, the elicited-attention target and the current gaze.

Uses matplotlib's object API with the Agg canvas (no display, no global pyplot state).
"""

from __future__ import annotations

import math
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, FancyArrow, Polygon

from rlbam.files.atomic_io import atomic_savefig
from rlbam.world.saliency import PAPER, SaliencyProfile, ranking
from rlbam.world.scene import ENVIRONMENT, OBJECT, TARGETS, Scene

#: One colour per social cue (colour-blind-safe-ish, Okabe-Ito based).
ACTIVITY_COLOURS: dict[str, str] = {
    "entering": "#009E73",
    "speaking": "#D55E00",
    "gesturing": "#E69F00",
    "leaving": "#CC79A7",
    "expression": "#F0E442",
    "passive": "#56B4E9",
    "idle": "#8C8C8C",
}
_ZONE_FILL = {"personal": "#FCE3D6", "social": "#FDF2E6", "public": "#FFFFFF"}
_TARGET_COLOUR = "#C0392B"
_GAZE_COLOUR = "#1F4E9C"
_OBJECT_COLOUR = "#7B4F2C"
_AHEAD_M = 2.5  # where the environment (and an empty slot) is drawn: straight ahead (docs/design.md#observation)


def _position(scene: Scene, target: int) -> tuple[float, float] | None:
    """Where a target is; None for the environment or an empty slot (drawn straight ahead)."""
    if target == OBJECT:
        return (scene.object.x, scene.object.y) if scene.object is not None else None
    if target == ENVIRONMENT:
        return None
    person = scene.person(target + 1)
    return (person.x, person.y) if person is not None else None


_LABEL_OFFSETS = ((0.0, -0.42), (0.0, 0.42), (0.7, 0.0), (-0.7, 0.0), (0.55, -0.36), (-0.55, -0.36), (0.55, 0.36), (-0.55, 0.36))


def _place_label(
    x: float, y: float, points: list[tuple[float, float]], labels: list[tuple[float, float]], scale: float
) -> tuple[float, float]:
    """A label spot next to (x, y), the candidate farthest from markers, arrows and labels.

    Distances are measured in label-box units (a label is wide and short), which is enough
    to keep up to six persons' labels from piling onto each other.
    """

    def clearance(cx: float, cy: float) -> float:
        near_points = (math.hypot((cx - px) / (0.55 * scale), (cy - py) / (0.22 * scale)) for px, py in points)
        near_labels = (math.hypot((cx - lx) / (1.0 * scale), (cy - ly) / (0.34 * scale)) for lx, ly in labels)
        return min([*near_points, *near_labels], default=math.inf)

    best, best_score = (x, y - 0.42 * scale), -math.inf
    for dx, dy in _LABEL_OFFSETS:
        cx, cy = x + dx * scale, y + dy * scale
        score = min(clearance(cx, cy), 1.2)  # past "clear", prefer the earlier (tidier) candidate
        if score > best_score + 1e-9:
            best, best_score = (cx, cy), score
    return best


def _facing_deg(x: float, y: float, theta_deg: float) -> float:
    """World direction a person faces: the direction to the robot rotated by theta (CCW +)."""
    return math.degrees(math.atan2(-y, -x)) + theta_deg


def view_limit(scene: Scene) -> float:
    """Half-width (m) of the drawn room: at least 4.5 m, more if someone stands farther out."""
    far = max([p.distance for p in scene.persons] + ([scene.object.distance] if scene.object else []) + [0.0])
    return max(4.5, far + 0.9)


def render_scene(
    scene: Scene,
    path: str | Path,
    *,
    profile: SaliencyProfile = PAPER,
    title: str | None = None,
) -> Path:
    """Draw ``scene`` top-down (the robot at the origin facing +x) and save it as a PNG.

    The ground-truth target (the elicited-attention argmax) is ringed and joined to the robot
    by a solid line; the scene's current gaze is a dotted line. Returns the path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ranked = ranking(scene, profile)
    best = ranked[0]

    lim = view_limit(scene)

    fig = Figure(figsize=(9.6, 7.2), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.06, 0.07, 0.64, 0.85))
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, robot's forward)")
    ax.set_ylabel("y (m, robot's left)")
    ax.grid(True, color="#EEEEEE", linewidth=0.6, zorder=0)
    ax.set_axisbelow(True)

    # Hall's proxemic zones: shaded disks, outermost first so that inner ones paint on top.
    ax.add_patch(Circle((0, 0), profile.social_limit_m, facecolor=_ZONE_FILL["social"], edgecolor="#C9A27E", lw=1.0, zorder=1))
    ax.add_patch(Circle((0, 0), profile.personal_limit_m, facecolor=_ZONE_FILL["personal"], edgecolor="#C97E5A", lw=1.0, zorder=1))
    label_at = math.radians(-130.0)  # behind the robot, where persons rarely stand
    for radius, name in ((profile.personal_limit_m * 0.55, "personal"), ((profile.personal_limit_m + profile.social_limit_m) / 2, "social"), (profile.social_limit_m + 0.45, "public")):
        ax.text(radius * math.cos(label_at), radius * math.sin(label_at), name, ha="center", va="center", fontsize=8, color="#9A6B4A", style="italic", zorder=2)
    for radius in (profile.personal_limit_m, profile.social_limit_m):
        ax.text(radius * math.cos(math.radians(-100)), radius * math.sin(math.radians(-100)) - 0.05, f"{radius:g} m", ha="center", va="top", fontsize=7, color="#B08060", zorder=2)

    # The robot: a triangle pointing along +x.
    ax.add_patch(Polygon([(0.32, 0.0), (-0.2, 0.2), (-0.2, -0.2)], closed=True, facecolor="#333333", edgecolor="black", zorder=6))

    # The ground-truth target: a solid line from the robot and a ring around the target.
    target_xy = _position(scene, best.action)
    if target_xy is None:  # the environment: straight ahead
        ax.plot([0.35, _AHEAD_M], [0, 0], color=_TARGET_COLOUR, lw=2.6, alpha=0.8, zorder=3)
        ax.add_patch(Circle((_AHEAD_M + 0.3, 0), 0.3, fill=False, edgecolor=_TARGET_COLOUR, lw=2.6, zorder=5))
        ax.text(_AHEAD_M + 0.3, -0.45, "environment", ha="center", va="top", fontsize=8, color=_TARGET_COLOUR, zorder=5)
    else:
        ax.plot([0, target_xy[0]], [0, target_xy[1]], color=_TARGET_COLOUR, lw=2.6, alpha=0.8, zorder=3)
        ax.add_patch(Circle(target_xy, 0.32, fill=False, edgecolor=_TARGET_COLOUR, lw=2.6, zorder=7))

    # The current gaze: a dotted line (an empty slot or the environment: straight ahead).
    gaze_xy = _position(scene, scene.gaze_index) or (_AHEAD_M, 0.0)
    ax.plot([0, gaze_xy[0]], [0, gaze_xy[1]], color=_GAZE_COLOUR, lw=1.8, ls=(0, (1, 2)), zorder=4)

    # The object, and joint attention: dashed lines from every person looking at it.
    if scene.object is not None:
        ox, oy = scene.object.x, scene.object.y
        for p in scene.persons:
            if p.activity == "passive":
                ax.plot([p.x, ox], [p.y, oy], color=ACTIVITY_COLOURS["passive"], lw=1.3, ls="--", zorder=4)
        ax.scatter([ox], [oy], marker="s", s=130, color=_OBJECT_COLOUR, edgecolor="black", zorder=8)

    # The persons: a disk in their cue's colour, a facing arrow, a label with slot and cue.
    obstacles: list[tuple[float, float]] = [(0.0, 0.0)]
    if scene.object is not None:
        obstacles.append((scene.object.x, scene.object.y))
    for p in scene.persons:
        facing = math.radians(_facing_deg(p.x, p.y, p.theta_deg))
        tip = (p.x + 0.5 * math.cos(facing), p.y + 0.5 * math.sin(facing))
        obstacles += [(p.x, p.y), tip, ((p.x + tip[0]) / 2, (p.y + tip[1]) / 2)]
        ax.add_patch(FancyArrow(p.x, p.y, tip[0] - p.x, tip[1] - p.y, width=0.035, head_width=0.16, head_length=0.14, length_includes_head=True, color="#444444", zorder=8))
        ax.add_patch(Circle((p.x, p.y), 0.17, facecolor=ACTIVITY_COLOURS[p.activity], edgecolor="black", lw=1.0, zorder=9))
    placed: list[tuple[float, float]] = []
    labels = [(p.x, p.y, f"P{p.slot} {p.activity}" + (f"\nEAM {p.eam:.0f}" if p.eam >= 0.5 else ""), "black") for p in scene.persons]
    if scene.object is not None:
        labels.append((scene.object.x, scene.object.y, "object", _OBJECT_COLOUR))
    scale = lim / 4.5  # label sizes are fixed in points, so they grow in metres as the room does
    for x, y, text, colour in labels:
        lx, ly = _place_label(x, y, obstacles, placed, scale)
        placed.append((lx, ly))
        ax.text(lx, ly, text, ha="center", va="center", fontsize=8, color=colour, zorder=10, bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.75})

    # Legend (outside the room, on the right) and the EA ranking under it.
    handles = [
        Line2D([], [], marker=">", ls="", color="#333333", markersize=9, label="robot (faces +x)"),
        Line2D([], [], color=_TARGET_COLOUR, lw=2.6, label=f"target (EA argmax): {best.target}"),
        Line2D([], [], color=_GAZE_COLOUR, lw=1.8, ls=(0, (1, 2)), label=f"current gaze: {scene.gaze}"),
    ]
    if scene.object is not None:
        handles.append(Line2D([], [], marker="s", ls="", color=_OBJECT_COLOUR, markersize=8, label="object"))
    if any(p.activity == "passive" for p in scene.persons):
        handles.append(Line2D([], [], color=ACTIVITY_COLOURS["passive"], ls="--", label="joint attention"))
    if scene.persons:
        handles.append(Line2D([], [], marker=r"$\rightarrow$", ls="", color="#444444", markersize=11, label="person facing"))
    for activity in ACTIVITY_COLOURS:
        if any(p.activity == activity for p in scene.persons):
            handles.append(Line2D([], [], marker="o", ls="", markerfacecolor=ACTIVITY_COLOURS[activity], markeredgecolor="black", markersize=8, label=activity))
    fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.72, 0.92), fontsize=8.5, frameon=False)

    lines = ["EA ranking (F + P + O + EAM):"]
    for s in ranked[:6]:
        lines.append(f"{s.target:<12}{s.ea:8.1f}")
    fig.text(0.73, 0.07, "\n".join(lines), family="monospace", fontsize=8, va="bottom", color="#333333")

    n = len(scene.persons)
    ax.set_title(title if title is not None else f"t = {scene.t:.2f} s   {n} person{'s' if n != 1 else ''}   target: {TARGETS[best.action]}", fontsize=11)
    return atomic_savefig(fig, path)
