"""Figures (matplotlib, headless): top-down scene maps and egocentric view strips."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from savibench.sim.scene import Scene  # noqa: E402
from savibench.sim.semantics import ROOM_TYPES  # noqa: E402
from savibench.sim.types import DOOR, WIDE_OPENING, ZONE_BOUNDARY, doorway_kinds  # noqa: E402

_ROOM_CMAP = plt.get_cmap("Pastel1", len(ROOM_TYPES))
# One colour per agent in every figure (curves of results files, training runs); an agent of a plugin takes one of
# the spare colours, by a hash of its name.
_AGENT_COLORS = {
    "savi": "tab:blue", "smt": "tab:cyan", "chen": "tab:red", "avwan": "tab:orange", "gan": "tab:olive",
    "objectgoal": "tab:purple", "random": "tab:gray", "oracle": "black", "planner-goal": "tab:green",
    "planner-sounding": "#5254a3", "savi/oracle-descriptor": "tab:pink", "savi/c-only": "tab:brown",
    "savi/l-only": "#393b79", "savi/no-aggregation": "#637939", "savi/off-policy": "#8c6d31",
    "savi/random-category": "#843c39", "savi/gru": "#7b4173",
}
_SPARE_COLORS = ("#6b6ecf", "#b5cf6b", "#e7ba52", "#d6616b", "#ce6dbd", "#9c9ede", "#e7969c", "#8ca252")


def agent_color(label: str) -> str:
    """The colour of an agent (an entry label such as 'savi/c-only' or 'random+perfect-stopping') in every
    figure: fixed for the reference agents and SAVi's ablations, stable by name for any other."""
    import zlib

    name = label.split("+")[0]
    return _AGENT_COLORS.get(name) or _SPARE_COLORS[zlib.crc32(name.encode()) % len(_SPARE_COLORS)]


def save_figure(fig, out: Path, dpi: float | None = None, labels: list | None = None) -> Path:
    """Lay ``fig`` out, write it to ``out`` (parent folders made; ``dpi`` None keeps the figure's) and
    close it; the path. ``labels``: the object labels :func:`draw_scene_map` returned, moved apart once the
    layout is final."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    if labels:
        _separate_labels(labels)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def draw_scene_map(scene: Scene, ax, labels: bool = True, graph: bool = True, ids: bool = False) -> list:
    """Draw rooms (coloured by type), doorways and wide openings, navigation nodes/edges and objects onto ``ax``;
    returns the labels, for :func:`save_figure` to move object labels off each other and off the rooms' names.

    Doorways are white gaps in the walls; wide openings white gaps with a green dashed line; zone boundaries
    (no wall between two zones of one open area) a thin dotted grey line. With ``ids``
    each object is labelled ``#id category`` (the id ``sounds listen --object`` and episodes use).
    """
    texts = []  # (label, half its object's height in metres; None for a room's label, which stays put)
    for room in scene.rooms:
        x0, y0, x1, y1 = room.bounds
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor=_ROOM_CMAP(ROOM_TYPES.index(room.type)),
                               edgecolor="black", linewidth=1.6))
        if labels:
            # Above the furniture (which may stand in the room's corner), on a faint backing so it stays legible.
            name = ax.text(x0 + 0.15, y1 - 0.15, room.type.replace("_", " "), fontsize=6, va="top", ha="left",
                           color="dimgray", style="italic", zorder=5,
                           bbox={"facecolor": "white", "alpha": 0.6, "edgecolor": "none", "pad": 0.6})
            texts.append((name, None))
    for door in scene.doorways:
        (ax_, ay), (bx, by) = door.endpoints
        ax.plot([ax_, bx], [ay, by], color="white", linewidth=2.4, solid_capstyle="butt")
        if door.kind == WIDE_OPENING:
            ax.plot([ax_, bx], [ay, by], color="tab:green", linewidth=1.2, linestyle=(0, (2, 1.5)), zorder=2)
        elif door.kind == ZONE_BOUNDARY:  # no wall: the room outlines' black line is painted over, then dotted
            ax.plot([ax_, bx], [ay, by], color="white", linewidth=2.4, solid_capstyle="butt", zorder=2)
            ax.plot([ax_, bx], [ay, by], color="dimgray", linewidth=0.9, linestyle=(0, (1, 2)), zorder=2)
    if graph:
        pos = scene.node_positions
        src, heading = np.nonzero(scene.forward_table >= 0)
        dst = scene.forward_table[src, heading]
        keep = src < dst
        segs = np.stack([pos[src[keep], :2], pos[dst[keep], :2]], axis=1)
        for (xa, ya), (xb, yb) in segs:
            ax.plot([xa, xb], [ya, yb], color="#9aa", linewidth=0.4, zorder=1)
        ax.scatter(pos[:, 0], pos[:, 1], s=2, color="#577", zorder=2)
    for obj in scene.objects:
        x0, y0, x1, y1 = obj.footprint
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor="#c84", edgecolor="#642",
                               alpha=0.8, zorder=3))
        if labels or ids:
            name = obj.category.replace("_", " ")
            texts.append((ax.text((x0 + x1) / 2, (y0 + y1) / 2, f"#{obj.id} {name}" if ids else name,
                                  fontsize=4.5, ha="center", va="center", zorder=4), (y1 - y0) / 2))
    xmax = max(r.bounds[2] for r in scene.rooms)
    ymax = max(r.bounds[3] for r in scene.rooms)
    ax.set_xlim(-0.5, xmax + 0.5)
    ax.set_ylim(-0.5, ymax + 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return texts


def _separate_labels(texts: list) -> None:
    """Move each object label that would overlap a room's name or an object label placed before it to just
    above, then just below, its object (inside the axes); one that overlaps wherever it goes is drawn smaller at
    its object's centre. ``texts`` are (label, half the object's height in metres, None for a room's name), in
    drawing order."""
    ax = texts[0][0].axes
    ax.figure.canvas.draw()  # the labels' extents need the final limits and layout
    renderer = ax.figure.canvas.get_renderer()
    to_metres = ax.transData.inverted()
    frame = ax.get_window_extent(renderer)
    placed = [text.get_window_extent(renderer) for text, half_height in texts if half_height is None]
    for text, half_height in (item for item in texts if item[1] is not None):
        x, y = text.get_position()
        box = text.get_window_extent(renderer)
        height = abs(to_metres.transform((0, box.height))[1] - to_metres.transform((0, 0))[1])
        for dy in (0.0, half_height + height / 2 + 0.05, -(half_height + height / 2 + 0.05)):
            text.set_position((x, y + dy))
            box = text.get_window_extent(renderer)
            inside = frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1
            if inside and not any(box.overlaps(other) for other in placed):
                break
        else:
            text.set_position((x, y))
            text.set_fontsize(3.5)
            box = text.get_window_extent(renderer)
        placed.append(box)


def save_scene_map(scene: Scene, path: Path, ids: bool = False) -> Path:
    """Write a top-down map PNG of ``scene`` (objects labelled with their ids when ``ids``)."""
    xmax = max(r.bounds[2] for r in scene.rooms)
    ymax = max(r.bounds[3] for r in scene.rooms)
    fig, ax = plt.subplots(figsize=(max(6, xmax * 0.45), max(4, ymax * 0.45)), dpi=150)
    labels = draw_scene_map(scene, ax, ids=ids)
    kinds = doorway_kinds(scene.doorways)
    ax.set_title(f"{scene.scene_id}: {len(scene.rooms)} rooms and zones, {kinds[DOOR]} doors, "
                 f"{kinds[WIDE_OPENING]} wide openings (green dashes), {kinds[ZONE_BOUNDARY]} zone boundaries (grey "
                 f"dots), {len(scene.objects)} "
                 f"objects, {scene.num_nodes} nodes", fontsize=8)
    return save_figure(fig, path, labels=labels)


def save_view_strip(scene: Scene, node: int, path: Path) -> Path:
    """Write a PNG with the four egocentric RGB views (top) and depth views (bottom) at ``node``."""
    fig, axes = plt.subplots(2, 4, figsize=(10, 5.4), dpi=120)
    names = ("+x (h=0)", "+y (h=1)", "-x (h=2)", "-y (h=3)")
    for heading in range(4):
        rgb, depth = scene.render(node, heading)
        axes[0, heading].imshow(rgb, interpolation="nearest")
        axes[0, heading].set_title(f"facing {names[heading]}", fontsize=8)
        axes[1, heading].imshow(depth[..., 0], cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        for ax in axes[:, heading]:
            ax.set_xticks([])
            ax.set_yticks([])
    x, y, _ = scene.node_positions[node]
    fig.suptitle(f"{scene.scene_id} node {node} at ({x:.1f}, {y:.1f}): RGB (top), depth 0-10 m (bottom)")
    return save_figure(fig, path)
