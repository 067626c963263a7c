"""Drawing of a mechanism: outline, bodies, hinges, actuators, outputs, deformed shape."""

from __future__ import annotations

import numpy as np

from .assembly import Model
from .geometry import rotation

__all__ = ["hinge_outline", "draw_mechanism", "deformed_points", "elastic_outline_map"]


def hinge_outline(h, n: int = 120) -> np.ndarray:
    """The hinge's material outline in the plane, (2n, 2) [m], from its profile t(x)."""
    x = np.linspace(0.0, h.model.profile.length, n)
    t = h.model.profile.t(x)
    local = np.concatenate([np.stack([x, 0.5 * t], 1), np.stack([x[::-1], -0.5 * t[::-1]], 1)])
    return h.start + local @ np.array([h.direction, [-h.direction[1], h.direction[0]]])


def elastic_outline_map(model: Model, body, per_edge: int = 24):
    """(points (P, 2), rows (P, 2, ndof)): an elastic body's outline, ``per_edge`` points
    per edge (not closed), and each point's displacement from the DOFs: its nearest mesh
    node's (within half an element of the outline's true motion)."""
    from scipy.spatial import cKDTree

    eb, slots = model.elastic[body.name]
    o = np.asarray(body.outline, float)
    s = np.linspace(0.0, 1.0, per_edge, endpoint=False)
    pts = (o[:, None, :] + s[None, :, None] * (np.roll(o, -1, axis=0) - o)[:, None, :])
    pts = pts.reshape(-1, 2)
    _, idx = cKDTree(eb.nodes.T).query(pts)
    rows = np.zeros((len(pts), 2, model.ndof))
    rows[:, :, slots] = eb.field.reshape(-1, 2, eb.size)[idx]
    return pts, rows


def deformed_points(model: Model, u: np.ndarray, scale: float, hinge_points: int = 120):
    """Body outlines and hinge outlines displaced by ``scale`` x the motion ``u``.

    Rigid bodies move rigidly (the exaggerated rotation is applied exactly, so the picture
    stays undistorted); an elastic body's outline follows its FEM field (each point of the
    outline, 24 per edge, moves as its nearest mesh node); a hinge's outline follows its
    nodes, interpolated along the hinge.
    """
    bodies = {}
    for b in model.spec.bodies:
        if b.name in model.elastic:
            pts, rows = elastic_outline_map(model, b)
            bodies[b.name] = pts + scale * (rows @ u)
            continue
        q = model.body_dofs[b.name] @ u * scale
        c, s = np.cos(q[2]), np.sin(q[2])
        rel = b.outline - b.centroid
        bodies[b.name] = b.centroid + q[:2] + rel @ np.array([[c, s], [-s, c]])
    hinges = {}
    for h in model.hinges:
        R = rotation(h.direction)[:2, :2]
        xb = h.segments.x_bounds
        nodes = np.array([S @ u for S in h.node_dofs]) * scale      # global (n+1, 3)
        pts = hinge_outline(h, hinge_points)
        local = (pts - h.start) @ R.T
        ux = np.interp(local[:, 0], xb, nodes[:, 0])
        uy = np.interp(local[:, 0], xb, nodes[:, 1])
        th = np.interp(local[:, 0], xb, nodes[:, 2])
        axis_pt = h.start + np.outer(local[:, 0], h.direction)
        off = pts - axis_pt
        c, s = np.cos(th), np.sin(th)
        rot = np.stack([c * off[:, 0] - s * off[:, 1], s * off[:, 0] + c * off[:, 1]], 1)
        hinges[h.name] = axis_pt + np.stack([ux, uy], 1) + rot
    return bodies, hinges


def draw_mechanism(model: Model, path: str | None = None, u: np.ndarray | None = None,
                   scale: float = 1.0, title: str | None = None, annotate: bool = True,
                   ax=None):
    """Draw the mechanism (and, with ``u``, its deformed shape exaggerated ``scale`` times).

    Writes a PNG to ``path`` when given; returns the matplotlib figure.
    """
    import matplotlib

    if ax is None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    spec = model.spec
    if ax is None:
        extent = np.vstack([b.outline for b in spec.bodies])
        w, hgt = np.ptp(extent[:, 0]), np.ptp(extent[:, 1])
        fig, ax = plt.subplots(figsize=(4.0 + 5.0 * w / max(w, hgt), 1.0 + 7.0 * hgt / max(w, hgt)))
    else:
        fig = ax.figure
    mm = 1e3
    centre = np.vstack([b.outline for b in spec.bodies]).mean(axis=0)
    for b in spec.bodies:
        face = "#b0b0b0" if b.grounded else "#9ecae1"
        ax.add_patch(Polygon(b.outline * mm, closed=True, facecolor=face, edgecolor="#333333",
                             lw=0.8, hatch="///" if b.grounded else None,
                             alpha=0.35 if u is not None else 1.0))
        if annotate:
            ax.annotate(b.name, b.centroid * mm, ha="center", va="center", fontsize=7,
                        color="#333333")
    for h in model.hinges:
        ax.add_patch(Polygon(hinge_outline(h) * mm, closed=True, facecolor="#fd8d3c",
                             edgecolor="#a63603", lw=0.6, alpha=0.35 if u is not None else 1.0))
        if annotate:
            mid = h.start + 0.5 * h.model.profile.length * h.direction
            normal = np.array([-h.direction[1], h.direction[0]])
            if normal @ (mid - centre) < 0:      # label on the side away from the centre
                normal = -normal
            ax.annotate(h.name, (mid + 0.6 * h.model.profile.end_thickness * normal) * mm,
                        ha="left" if normal[0] > 0.3 else "right" if normal[0] < -0.3
                        else "center", va="center", fontsize=6, color="#a63603")
    if u is not None:
        bodies, hinges = deformed_points(model, u, scale)
        for b in spec.bodies:
            ax.add_patch(Polygon(bodies[b.name] * mm, closed=True,
                                 facecolor="#b0b0b0" if b.grounded else "#3182bd",
                                 edgecolor="#08306b", lw=0.8, alpha=0.9))
        for name, pts in hinges.items():
            ax.add_patch(Polygon(pts * mm, closed=True, facecolor="#e6550d", edgecolor="#7f2704",
                                 lw=0.6))
    span = np.ptp(np.vstack([b.outline for b in spec.bodies]), axis=0).max()
    for a in spec.actuators:
        L = 0.12 * span
        tail = a.point - a.direction * L
        ax.annotate("", xy=a.point * mm, xytext=tail * mm,
                    arrowprops=dict(arrowstyle="-|>", color="#cb181d", lw=1.6))
        if annotate:
            ax.annotate(a.name, tail * mm, ha="center", va="top", fontsize=7, color="#cb181d")
    for o in spec.outputs:
        ax.plot(*(o.point * mm), "o", color="#54278f", ms=4)
        if annotate:
            right = o.point[0] >= centre[0]
            ax.annotate(o.name, o.point * mm, xytext=(5 if right else -5, 5),
                        textcoords="offset points", ha="left" if right else "right",
                        fontsize=7, color="#54278f")
    pts = [b.outline for b in spec.bodies] + [np.array([a.point - a.direction * 0.16 * span])
                                              for a in spec.actuators]
    lo, hi = np.vstack(pts).min(axis=0), np.vstack(pts).max(axis=0)
    pad = 0.06 * span
    ax.set_xlim((lo[0] - pad) * mm, (hi[0] + pad) * mm)
    ax.set_ylim((lo[1] - pad) * mm, (hi[1] + pad) * mm)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(title or spec.name, fontsize=9)
    ax.grid(True, lw=0.3, alpha=0.5)
    fig.tight_layout()
    if path:
        fig.savefig(path, dpi=160)
    return fig
