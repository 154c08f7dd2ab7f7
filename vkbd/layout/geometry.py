"""Key outlines as convex polygons in the keyboard frame, and a separating-axis overlap test."""

from __future__ import annotations

import math

import numpy as np

CIRCLE_SEGMENTS = 32


def hexagon_outline(diameter: float) -> np.ndarray:
    """Pointy-top regular hexagon; `diameter` is across corners (the 'nominal diameter')."""
    r = diameter / 2.0
    angles = np.radians(90.0 + 60.0 * np.arange(6))
    return np.stack([r * np.cos(angles), r * np.sin(angles)], axis=1)


def rectangle_outline(width: float, height: float) -> np.ndarray:
    w, h = width / 2.0, height / 2.0
    return np.array([[-w, -h], [w, -h], [w, h], [-w, h]], dtype=float)


def circle_outline(diameter: float) -> np.ndarray:
    r = diameter / 2.0
    a = np.linspace(0.0, 2 * math.pi, CIRCLE_SEGMENTS, endpoint=False)
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


def _axes(poly: np.ndarray) -> np.ndarray:
    edges = np.roll(poly, -1, axis=0) - poly
    normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def overlap_depth(a: np.ndarray, b: np.ndarray) -> float:
    """Penetration depth of two convex polygons (metres); <= 0 means they do not overlap."""
    depth = math.inf
    for axis in np.concatenate([_axes(a), _axes(b)]):
        pa, pb = a @ axis, b @ axis
        d = min(pa.max(), pb.max()) - max(pa.min(), pb.min())
        if d <= 0:
            return d
        depth = min(depth, d)
    return depth
