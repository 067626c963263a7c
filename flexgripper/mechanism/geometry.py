"""Plane geometry of bodies: polygon mass properties and point-to-outline distance [SI]."""

from __future__ import annotations

import numpy as np

__all__ = ["polygon_properties", "distance_to_polygon", "rotation", "rigid_transfer",
           "point_force"]


def polygon_properties(outline: np.ndarray):
    """(area [m^2], centroid (2,) [m], polar second moment about the centroid [m^4]).

    Shoelace formulas for a simple polygon (either orientation); the polar moment
    J = int (x^2 + y^2) dA about the centroid, so a plate of thickness w and density rho has
    mass rho w A and rotary inertia rho w J.
    """
    p = np.asarray(outline, dtype=float)
    x, y = p[:, 0], p[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum()
    cx = ((x + xn) * cross).sum() / (6.0 * area)
    cy = ((y + yn) * cross).sum() / (6.0 * area)
    ixx = ((y * y + y * yn + yn * yn) * cross).sum() / 12.0   # int y^2 dA about the origin
    iyy = ((x * x + x * xn + xn * xn) * cross).sum() / 12.0
    a = abs(area)
    s = np.sign(area)
    J = s * (ixx + iyy) - a * (cx * cx + cy * cy)
    return a, np.array([cx, cy]), J


def distance_to_polygon(point, outline: np.ndarray) -> float:
    """0 inside or on the outline, else the distance to it [m]."""
    from matplotlib.path import Path

    p = np.asarray(point, dtype=float)
    poly = np.asarray(outline, dtype=float)
    if Path(poly).contains_point(p):
        return 0.0
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(((p - a) * ab).sum(axis=1) / np.maximum((ab * ab).sum(axis=1), 1e-300), 0, 1)
    closest = a + t[:, None] * ab
    return float(np.min(np.linalg.norm(closest - p, axis=1)))


def rotation(direction) -> np.ndarray:
    """3x3 map of (ux, uy, theta) from the global frame to the frame whose x is ``direction``."""
    c, s = direction
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def rigid_transfer(from_point, to_point) -> np.ndarray:
    """3x3 map of a small rigid motion (ux, uy, theta) at one point to another point."""
    dx, dy = np.asarray(to_point, float) - np.asarray(from_point, float)
    return np.array([[1.0, 0.0, -dy], [0.0, 1.0, dx], [0.0, 0.0, 1.0]])


def point_force(origin, point, direction) -> np.ndarray:
    """(Fx, Fy, Mz) about ``origin`` of a unit force along ``direction`` at ``point``: the
    generalised force on the (ux, uy, theta) of a rigid body or face at ``origin``."""
    d = np.array([direction[0], direction[1], 0.0])
    return rigid_transfer(origin, point).T @ d
