"""Declarative keyboard layouts (pydantic v2). See docs/layouts.md and docs/layout.schema.json.

Keyboard frame: origin at the layout's origin, x to the user's right, y away from the user in the
keyboard plane, z the plane's normal (towards the user's side). The pose places this frame in the
thorax frame (origin at the manubrium, x forward, y left, z up).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from vkbd.layout import geometry

SPACE = "space"
Shape = Literal["hexagon", "rectangle", "circle"]


def _check_label(label: str) -> str:
    if label == SPACE:
        return label
    if len(label) != 1 or not label.isprintable() or label.isspace():
        raise ValueError(f"label {label!r} must be one printable, non-blank character or 'space'")
    return label


class Pose(BaseModel):
    """Where the keyboard is, relative to the manubrium (thorax frame)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    position_m: tuple[float, float, float] = Field(
        description="keyboard origin: forward (x), left (y), up (z) of the manubrium, metres")
    tilt_deg: float = Field(0.0, ge=-90, le=90,
                            description="rotation about the lateral axis; positive tilts the surface towards the user")


class PressRule(BaseModel):
    """How the keyboard detects a key press (docs/layouts.md#key-presses). Default: the paper's rule, so
    that a layout written without `press` keeps its meaning; `{"bodies": "fingertip"}` is what VR
    keyboards that track the index fingertip do, and what the default keyboard declares."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    bodies: Literal["fingertip", "arm"] = Field("arm", description=(
        "fingertip: only the index fingertip presses (a tracked-finger VR keyboard); arm: any arm body "
        "touching a drawn key presses it (the paper)"))
    point: Literal["crossing", "lowest"] = Field("crossing", description=(
        "fingertip presses: where the press lands, where the fingertip first reaches the key plane "
        "(crossing) or at the lowest point of the tap (lowest), registered when the fingertip turns back"))
    zone: Literal["cell", "key"] = Field("cell", description=(
        "fingertip presses: a press belongs to the nearest key if it lies on the drawn key (key) or within "
        "its cell, the outline grown by half the gap to its nearest neighbour (cell)"))


class Key(BaseModel):
    """One key: the character it types, where its centre is, and its outline."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    label: str = Field(description="the character the key types; 'space' for the space bar")
    x: float = Field(description="centre, metres, keyboard frame (to the right)")
    y: float = Field(description="centre, metres, keyboard frame (away from the user)")
    shape: Shape = "hexagon"
    size_m: float | tuple[float, float] = Field(
        description="hexagon: diameter across corners; circle: diameter; rectangle: [width, height]")

    _check = field_validator("label")(classmethod(lambda cls, v: _check_label(v)))

    @model_validator(mode="after")
    def _size_fits_shape(self) -> "Key":
        sizes = self.size_m if isinstance(self.size_m, tuple) else (self.size_m,)
        if self.shape == "rectangle" and len(sizes) != 2:
            raise ValueError(f"key {self.label!r}: a rectangle needs size_m [width, height]")
        if self.shape != "rectangle" and len(sizes) != 1:
            raise ValueError(f"key {self.label!r}: a {self.shape} needs one size_m (diameter)")
        for s in sizes:
            if not s > 0:
                raise ValueError(f"key {self.label!r}: size_m must be positive, got {s}")
        return self

    @property
    def char(self) -> str:
        return " " if self.label == SPACE else self.label

    @property
    def center(self) -> tuple[float, float]:
        return (self.x, self.y)

    def outline(self) -> np.ndarray:
        """Corner points (N x 2) in the keyboard frame."""
        if self.shape == "hexagon":
            local = geometry.hexagon_outline(float(self.size_m))
        elif self.shape == "circle":
            local = geometry.circle_outline(float(self.size_m))
        else:
            w, h = self.size_m  # type: ignore[misc]
            local = geometry.rectangle_outline(w, h)
        return local + np.array([self.x, self.y])

    @property
    def radius_m(self) -> float:
        """Half the key's smaller extent: the target radius the curricula shrink to."""
        if self.shape == "rectangle":
            return min(self.size_m) / 2.0  # type: ignore[arg-type]
        return float(self.size_m) / 2.0


class Row(BaseModel):
    """Compact form: a row of same-shaped keys, centred on x = stagger."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    labels: str | list[str] = Field(description="one label per key, e.g. 'qwertyuiop'")
    y: float = Field(description="row centre line, metres")
    stagger_m: float = 0.0


class RowBlock(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    pitch_m: float = Field(gt=0, description="centre-to-centre distance within a row")
    shape: Shape = "hexagon"
    size_m: float | tuple[float, float]
    rows: list[Row]

    @field_validator("size_m")
    @classmethod
    def _positive(cls, v):
        for s in (v if isinstance(v, tuple) else (v,)):
            if not s > 0:
                raise ValueError(f"size_m must be positive, got {s}")
        return v

    def expand(self) -> list[dict]:
        keys = []
        for row in self.rows:
            labels = list(row.labels) if isinstance(row.labels, str) else row.labels
            n = len(labels)
            for i, label in enumerate(labels):
                x = (i - (n - 1) / 2.0) * self.pitch_m + row.stagger_m
                keys.append(dict(label=label, x=round(x, 6), y=row.y, shape=self.shape, size_m=self.size_m))
        return keys


def structural_problems(keys: list[Key], invalid_labels: set[str] = frozenset()) -> list[str]:
    """Every duplicate label, overlap and a missing space bar: one line each. `invalid_labels`: labels of
    keys already reported as invalid (a space key with a bad field is not a missing one)."""
    problems = []
    seen: dict[str, int] = {}
    for i, k in enumerate(keys):
        if k.label in seen:
            problems.append(f"duplicate label {k.label!r}")
        seen.setdefault(k.label, i)
    if SPACE not in seen and SPACE not in invalid_labels:
        problems.append("layout has no 'space' key")
    outlines = [k.outline() for k in keys]
    centres = np.array([[k.x, k.y] for k in keys], dtype=float).reshape(-1, 2)
    reach = np.array([np.linalg.norm(o - c, axis=1).max() for o, c in zip(outlines, centres)])
    # only keys whose circumscribed circles meet can overlap: the exact test for those pairs alone
    near = np.linalg.norm(centres[:, None] - centres[None], axis=-1) < reach[:, None] + reach[None] + 1e-9
    for i in range(len(keys)):
        for j in np.flatnonzero(near[i, i + 1:]) + i + 1:
            d = geometry.overlap_depth(outlines[i], outlines[j])
            if d > 1e-9:
                problems.append(f"keys {keys[i].label!r} and {keys[j].label!r} overlap by {d * 1000:.1f} mm")
    return problems


class Layout(BaseModel):
    """A keyboard: name, pose and keys (explicit `keys` and/or compact `rows`)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    name: str = Field(min_length=1)
    description: str = ""
    pose: Pose
    rows: RowBlock | None = Field(None, description="compact form: rows of same-shaped keys, expanded into `keys`")
    keys: list[Key] = Field(default_factory=list)
    press: PressRule = Field(default_factory=PressRule, description="how a key press is detected")
    surface_margin_m: float = Field(0.06, ge=0, description=(
        "surface condition: how far the rigid surface (the desk) reaches beyond the keys on every side"))

    @model_validator(mode="before")
    @classmethod
    def _expand_rows(cls, data):
        if isinstance(data, dict) and data.get("rows") is not None:
            data = dict(data)
            block = RowBlock.model_validate(data.pop("rows"))
            data["keys"] = block.expand() + list(data.get("keys", []))
        return data

    @model_validator(mode="after")
    def _check_keys(self) -> "Layout":
        problems = structural_problems(self.keys)
        if problems:
            raise ValueError("\n".join(problems))
        return self

    # ---- geometry -------------------------------------------------------------------------
    def key(self, label: str) -> Key:
        for k in self.keys:
            if k.label == label:
                return k
        raise KeyError(label)

    @property
    def labels(self) -> list[str]:
        return [k.label for k in self.keys]

    @property
    def chars(self) -> set[str]:
        return {k.char for k in self.keys}

    def label_of(self, char: str) -> str:
        return SPACE if char == " " else char

    def centers(self) -> np.ndarray:
        return np.array([k.center for k in self.keys], dtype=float)

    def rotation(self) -> np.ndarray:
        """3x3 matrix whose columns are the keyboard axes (x, y, z) in the thorax frame."""
        t = math.radians(self.pose.tilt_deg)
        ex = np.array([0.0, -1.0, 0.0])  # user's right
        ey = np.array([math.cos(t), 0.0, math.sin(t)])  # away from the user, raised by the tilt
        ez = np.cross(ex, ey)
        return np.stack([ex, ey, ez], axis=1)

    def to_thorax(self, xy) -> np.ndarray:
        """Keyboard-plane points (..., 2) or (..., 3) -> thorax frame (..., 3)."""
        p = np.asarray(xy, dtype=float)
        if p.shape[-1] == 2:
            p = np.concatenate([p, np.zeros(p.shape[:-1] + (1,))], axis=-1)
        return p @ self.rotation().T + np.asarray(self.pose.position_m)

    def to_keyboard(self, xyz) -> np.ndarray:
        """Thorax-frame points (..., 3) -> keyboard frame (..., 3)."""
        p = np.asarray(xyz, dtype=float) - np.asarray(self.pose.position_m)
        return p @ self.rotation()

    def key_at(self, xy) -> np.ndarray:
        """Index of the key each point (..., 2) lies on, else the key whose outline is nearest.

        For keys of one size and shape this is the nearest key centre (the paper's rule); unlike it, a
        touch on the end of the wide space bar is a space, not the letter whose centre is nearer.
        """
        return self.nearest_key(xy)[0]

    def nearest_key(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """(`key_at`, the signed distance (m) from each point to that key's outline: < 0 inside)."""
        if not hasattr(self, "_edges"):
            normals, offsets = [], []
            for k in self.keys:
                poly = k.outline()
                edge = np.roll(poly, -1, axis=0) - poly
                n = np.stack([edge[:, 1], -edge[:, 0]], axis=1)  # outward for counter-clockwise outlines
                n /= np.linalg.norm(n, axis=1, keepdims=True)
                normals.append(n)
                offsets.append((n * poly).sum(1))
            m = max(len(n) for n in normals)
            N = np.zeros((len(self.keys), m, 2))
            O = np.full((len(self.keys), m), np.inf)  # padding edges never bind
            for i, (n, o) in enumerate(zip(normals, offsets)):
                N[i, :len(n)], O[i, :len(o)] = n, o
            object.__setattr__(self, "_edges", (N, O))
        N, O = self._edges
        p = np.asarray(xy, dtype=float)[..., :2]
        if p.ndim == 1:  # one point (a press): the same products and sums as the einsum, without its set-up
            dist = (N[..., 0] * p[0] + N[..., 1] * p[1] - O).max(axis=-1)
            k = dist.argmin()
            return k, dist[k]
        signed = np.einsum("kmd,...d->...km", N, p) - O  # >0 outside that edge
        dist = np.max(signed, axis=-1)  # signed distance to each convex key (exact inside and along edges)
        k = np.argmin(dist, axis=-1)
        return k, np.take_along_axis(dist, np.expand_dims(k, -1), -1)[..., 0]

    def cell_margin(self) -> float:
        """Half the gap between the outlines of the two closest keys, along the line joining their
        centres: how far a key's cell reaches beyond its drawn outline (PressRule.zone = 'cell')."""
        c = self.centers()
        if len(c) < 2:
            return 0.0
        d = np.sqrt(((c[:, None] - c[None]) ** 2).sum(-1))
        d[np.diag_indices_from(d)] = np.inf
        i, j = np.unravel_index(np.argmin(d), d.shape)
        u = (c[j] - c[i]) / d[i, j]
        reach_i = float(((self.keys[i].outline() - c[i]) @ u).max())
        reach_j = float(((self.keys[j].outline() - c[j]) @ -u).max())
        return max(0.0, float(d[i, j]) - reach_i - reach_j) / 2.0

    def min_center_distance(self) -> float:
        c = self.centers()
        d = np.sqrt(((c[:, None] - c[None]) ** 2).sum(-1))
        d[np.diag_indices_from(d)] = np.inf
        return float(d.min())

    def scaled(self, key_scale: float = 1.0, **pose_changes) -> "Layout":
        """A variant with key sizes and pitch scaled together and the pose changed (design sweeps)."""
        return self.resized(size_scale=key_scale, pitch_scale=key_scale, **pose_changes)

    def resized(self, size_scale: float = 1.0, pitch_scale: float = 1.0, **pose_changes) -> "Layout":
        """A variant whose key outlines scale by `size_scale` and key centres by `pitch_scale` (about the
        keyboard origin): smaller keys at the same pitch, or the same keys spread out."""
        keys = []
        for k in self.keys:
            size = tuple(s * size_scale for s in k.size_m) if isinstance(k.size_m, tuple) else k.size_m * size_scale
            keys.append(k.model_copy(update=dict(x=k.x * pitch_scale, y=k.y * pitch_scale, size_m=size)))
        pose = self.pose.model_copy(update=pose_changes)
        return Layout(name=self.name, description=self.description, pose=pose, keys=keys, press=self.press,
                      surface_margin_m=self.surface_margin_m)

    def half_extents(self) -> np.ndarray:
        """(n_keys, 2) half the width and height of each key's outline along the keyboard axes (m)."""
        out = np.empty((len(self.keys), 2))
        for i, k in enumerate(self.keys):
            o = k.outline()
            out[i] = (o.max(0) - o.min(0)) / 2.0
        return out


def mirror_layout(layout: Layout) -> Layout:
    """Reflect the keyboard about the thorax mid-plane: typing it with the right arm is the left
    hand typing the original (Sect. 3.6). Key x and pose y change sign; labels stay."""
    px, py, pz = layout.pose.position_m
    keys = [k.model_copy(update=dict(x=-k.x)) for k in layout.keys]
    return Layout(name=f"{layout.name}-mirrored", description=layout.description,
                  pose=layout.pose.model_copy(update=dict(position_m=(px, -py, pz))), keys=keys,
                  press=layout.press, surface_margin_m=layout.surface_margin_m)


def mirror_keyboard_xy(xy) -> np.ndarray:
    """Reflect keyboard-frame points about the mid-plane's trace on the keyboard (x -> -x)."""
    q = np.array(xy, dtype=float).copy()
    q[..., 0] *= -1.0
    return q
