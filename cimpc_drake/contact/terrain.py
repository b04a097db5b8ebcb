"""Terrains: one description for the planner's analytic distance and Drake's geometry.

A :class:`Terrain` is a set of named :class:`Surface` objects. A contact point
is paired with one named surface (``ContactPoint.surface``); the planner
evaluates that surface's analytic functions, and :meth:`Terrain.add_to_plant`
registers matching collision and visual geometry on the world body of a
MultibodyPlant so that Drake's own contact physics sees the same terrain.

Analytic part (numpy only, vectorised over points ``p`` of shape ``(..., 3)``):

* ``phi(p)`` (shape ``(...)``): signed-distance-like gap, positive on the free
  side. For height-field surfaces it is the vertical gap ``z - height(x)``
  (as in the paper), for walls the horizontal distance.
* ``grad(p)`` = dphi/dp ``(..., 3)``, ``hessian(p)`` = d2phi/dp2 ``(..., 3, 3)``.
* ``normal(p)`` = grad / |grad| (unit, ``(..., 3)``).
* ``tangents(p)`` ``(..., 3, 2)``: column 0 is the in-plane (x-z) tangent
  ``t1 = y_hat x n``, column 1 is ``t2 = y_hat``; ``(t1, t2, n)`` is a
  right-handed orthonormal frame. For flat ground ``t1 = +x``.

Every surface here is a profile in x extruded along y (so planar robots in the
x-z plane and 3-D robots share it; the y coordinate of ``p`` is ignored).
Profiles are smooth (height fields C2) so the planner can differentiate them;
the Drake geometry is the unsmoothed shape (boxes, half spaces, tilted boxes
approximating curved profiles). The two agree away from smoothed edges.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

__all__ = [
    "Surface",
    "HeightField",
    "FlatGround",
    "SinusoidalGround",
    "PiecewiseLinearGround",
    "StepGround",
    "Wall",
    "Terrain",
    "flat",
    "sinusoid",
    "piecewise_linear",
    "stairs",
    "box_step",
    "wall",
    "walls",
    "combine",
]


# ----------------------------------------------------------------------------- validation helpers
def _finite(name: str, value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return x


def _positive(name: str, value: Any) -> float:
    x = _finite(name, value)
    if x <= 0.0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    return x


def _finite_tuple(name: str, values: Any, *, min_len: int = 0) -> tuple[float, ...]:
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        raise ValueError(f"{name} must be a sequence of finite numbers, got {values!r}")
    out = tuple(_finite(f"{name}[{i}]", v) for i, v in enumerate(values))
    if len(out) < min_len:
        raise ValueError(f"{name} needs at least {min_len} entries, got {len(out)}")
    return out


def _check_spacing(name: str, values: tuple[float, ...], w: float) -> None:
    """``values`` must increase by at least the smoothing width ``w``."""
    for i in range(1, len(values)):
        if values[i] - values[i - 1] < w:
            raise ValueError(
                f"{name} must increase by at least smoothing = {w} "
                f"({name}[{i - 1}] = {values[i - 1]}, {name}[{i}] = {values[i]})"
            )


def _points(p: Any) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    if p.ndim == 0 or p.shape[-1] != 3:
        raise ValueError(f"p must have shape (..., 3), got {p.shape}")
    return p


# ----------------------------------------------------------------------------- smooth primitives
# Smoothed unit step S(u) over the band |u| <= w/2 (quintic smoothstep, C2) and
# smoothed ramp R(u) = integral of S (C3), exact (0 or 1 / 0 or u) outside the band.
def _smooth_step(u: np.ndarray, w: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.clip(u / w + 0.5, 0.0, 1.0)
    s = t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
    ds = 30.0 * t * t * (1.0 - t) ** 2 / w
    dds = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t) / (w * w)
    return s, ds, dds


def _smooth_ramp(u: np.ndarray, w: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.clip(u / w + 0.5, 0.0, 1.0)
    # integral of the quintic smoothstep: w * (t^6 - 3 t^5 + 2.5 t^4)
    inside = w * t**4 * (2.5 + t * (-3.0 + t))
    r = np.where(u >= 0.5 * w, u, np.where(u <= -0.5 * w, 0.0, inside))
    s, ds, _ = _smooth_step(u, w)
    return r, s, ds


# ----------------------------------------------------------------------------- surfaces
class Surface(ABC):
    """One contact surface: analytic gap function plus its Drake geometry.

    Subclasses provide ``phi``, ``grad``, ``hessian`` and ``_register``; the
    normal and tangents follow from ``grad`` (all normals lie in the x-z plane).
    """

    @abstractmethod
    def phi(self, p: np.ndarray) -> np.ndarray:
        """Gap at points ``p`` (..., 3), positive on the free side; shape (...)."""

    @abstractmethod
    def grad(self, p: np.ndarray) -> np.ndarray:
        """d phi / d p, shape (..., 3)."""

    @abstractmethod
    def hessian(self, p: np.ndarray) -> np.ndarray:
        """d2 phi / d p2, shape (..., 3, 3)."""

    def normal(self, p: np.ndarray) -> np.ndarray:
        """Unit normal grad / |grad|, shape (..., 3)."""
        g = self.grad(p)
        return g / np.linalg.norm(g, axis=-1, keepdims=True)

    def tangents(self, p: np.ndarray) -> np.ndarray:
        """Orthonormal tangent basis (..., 3, 2): columns ``y_hat x n`` and ``y_hat``."""
        n = self.normal(p)
        t = np.zeros(n.shape + (2,))
        t[..., 0, 0] = n[..., 2]
        t[..., 2, 0] = -n[..., 0]
        t[..., 1, 1] = 1.0
        return t

    @abstractmethod
    def _register(self, add: "_GeometryAdder") -> None:
        """Add this surface's collision/visual shapes through ``add``."""


class HeightField(Surface):
    """Ground given as z = height(x); phi is the vertical gap z - height(x)."""

    @abstractmethod
    def height(self, x: np.ndarray) -> np.ndarray:
        """Ground height at x."""

    @abstractmethod
    def height_derivatives(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(height, slope, curvature) = (h, h', h'') at x."""

    def phi(self, p):
        """Signed distance-like gap z − h(x) of points ``p`` (..., 3)."""
        p = _points(p)
        return p[..., 2] - self.height(p[..., 0])

    def grad(self, p):
        """Gradient of :meth:`phi` at points ``p``: (−h'(x), 0, 1)."""
        p = _points(p)
        _, dh, _ = self.height_derivatives(p[..., 0])
        g = np.zeros(p.shape)
        g[..., 0] = -dh
        g[..., 2] = 1.0
        return g

    def hessian(self, p):
        """Hessian of :meth:`phi` at points ``p`` (..., 3, 3): only −h''(x) at (0, 0)."""
        p = _points(p)
        _, _, ddh = self.height_derivatives(p[..., 0])
        hess = np.zeros(p.shape + (3,))
        hess[..., 0, 0] = -ddh
        return hess


@dataclass(frozen=True)
class FlatGround(HeightField):
    """Flat ground at height ``z0`` (phi = z - z0). Drake: HalfSpace + visual box."""

    z0: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "z0", _finite("z0", self.z0))

    def height(self, x):
        """Height h(x) = z0."""
        return np.full(np.shape(x), self.z0)

    def height_derivatives(self, x):
        """(h, h', h'') at ``x``: z0, 0, 0."""
        shape = np.shape(x)
        return np.full(shape, self.z0), np.zeros(shape), np.zeros(shape)

    def _register(self, add):
        add.half_space(self.z0)


@dataclass(frozen=True)
class SinusoidalGround(HeightField):
    """height(x) = z0 + amplitude * sin(2 pi x / wavelength + phase).

    Drake geometry: tilted boxes along chords of the profile, ``segments_per_wavelength``
    per wavelength over the terrain's x range.
    """

    amplitude: float
    wavelength: float
    phase: float = 0.0
    z0: float = 0.0
    segments_per_wavelength: int = 32

    def __post_init__(self):
        object.__setattr__(self, "amplitude", _finite("amplitude", self.amplitude))
        object.__setattr__(self, "wavelength", _positive("wavelength", self.wavelength))
        object.__setattr__(self, "phase", _finite("phase", self.phase))
        object.__setattr__(self, "z0", _finite("z0", self.z0))
        n = self.segments_per_wavelength
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 4:
            raise ValueError(f"segments_per_wavelength must be an integer >= 4, got {n!r}")

    def height_derivatives(self, x):
        """(h, h', h'') of the sinusoid at ``x``."""
        k = 2.0 * math.pi / self.wavelength
        a = k * np.asarray(x, dtype=float) + self.phase
        s, c = np.sin(a), np.cos(a)
        return (self.z0 + self.amplitude * s, self.amplitude * k * c, -self.amplitude * k * k * s)

    def height(self, x):
        """Height h(x) of the sinusoid."""
        return self.height_derivatives(x)[0]

    def _register(self, add):
        x0, x1 = add.x_range
        n = max(1, int(math.ceil((x1 - x0) / self.wavelength * self.segments_per_wavelength)))
        xs = np.linspace(x0, x1, n + 1)
        add.polyline(xs, self.height(xs))


@dataclass(frozen=True)
class PiecewiseLinearGround(HeightField):
    """Piecewise linear profile, kinks smoothed over ``smoothing`` metres.

    ``slopes[0]`` holds left of ``breakpoints[0]``, ``slopes[i]`` between
    ``breakpoints[i-1]`` and ``breakpoints[i]``, ``slopes[-1]`` right of the last
    breakpoint (so ``len(slopes) == len(breakpoints) + 1``). ``z0`` is the
    (unsmoothed) height at ``breakpoints[0]``. Each kink is replaced by a C3
    blend over ``|x - x_i| <= smoothing / 2``; outside these bands the profile
    is exactly linear. Drake geometry: one tilted box per linear piece.
    """

    breakpoints: tuple[float, ...]
    slopes: tuple[float, ...]
    z0: float = 0.0
    smoothing: float = 0.05

    def __post_init__(self):
        bps = _finite_tuple("breakpoints", self.breakpoints, min_len=1)
        slopes = _finite_tuple("slopes", self.slopes)
        if len(slopes) != len(bps) + 1:
            raise ValueError(
                f"slopes must have len(breakpoints) + 1 = {len(bps) + 1} entries, got {len(slopes)}"
            )
        w = _positive("smoothing", self.smoothing)
        _check_spacing("breakpoints", bps, w)
        object.__setattr__(self, "breakpoints", bps)
        object.__setattr__(self, "slopes", slopes)
        object.__setattr__(self, "z0", _finite("z0", self.z0))
        object.__setattr__(self, "smoothing", w)

    def height_derivatives(self, x):
        """(h, h', h'') of the smoothed piecewise-linear profile at ``x``."""
        x = np.asarray(x, dtype=float)
        s0 = self.slopes[0]
        h = self.z0 + s0 * (x - self.breakpoints[0])
        dh = np.full(x.shape, s0)
        ddh = np.zeros(x.shape)
        for i, xb in enumerate(self.breakpoints):
            jump = self.slopes[i + 1] - self.slopes[i]
            r, dr, ddr = _smooth_ramp(x - xb, self.smoothing)
            h = h + jump * r
            dh = dh + jump * dr
            ddh = ddh + jump * ddr
        return h, dh, ddh

    def height(self, x):
        """Height h(x) of the smoothed piecewise-linear profile."""
        return self.height_derivatives(x)[0]

    def vertices(self, x_range: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        """Unsmoothed polyline (xs, zs) through the kinks, clipped to ``x_range``."""
        x0, x1 = x_range
        inner = [b for b in self.breakpoints if x0 < b < x1]
        xs = np.array([x0, *inner, x1])
        # unsmoothed height: the smoothed one equals it away from kinks, so
        # evaluate the linear pieces exactly.
        zs = np.empty_like(xs)
        for k, xv in enumerate(xs):
            z = self.z0 + self.slopes[0] * (xv - self.breakpoints[0])
            for i, xb in enumerate(self.breakpoints):
                z += (self.slopes[i + 1] - self.slopes[i]) * max(0.0, xv - xb)
            zs[k] = z
        return xs, zs

    def _register(self, add):
        xs, zs = self.vertices(add.x_range)
        add.polyline(xs, zs)


@dataclass(frozen=True)
class StepGround(HeightField):
    """Piecewise constant profile: height jumps by ``jumps[i]`` at ``edges[i]``.

    height(x) = z0 + sum_i jumps[i] * S((x - edges[i]) / smoothing), with S a
    quintic (C2) smoothed unit step over ``|x - edge| <= smoothing / 2`` (for
    the planner). Drake geometry: a half space at the lowest level plus one box
    per raised level, with sharp edges. Used by :func:`stairs` and :func:`box_step`.
    """

    edges: tuple[float, ...]
    jumps: tuple[float, ...]
    z0: float = 0.0
    smoothing: float = 0.02

    def __post_init__(self):
        edges = _finite_tuple("edges", self.edges, min_len=1)
        jumps = _finite_tuple("jumps", self.jumps)
        if len(jumps) != len(edges):
            raise ValueError(f"jumps must have len(edges) = {len(edges)} entries, got {len(jumps)}")
        if any(j == 0.0 for j in jumps):
            raise ValueError("jumps must be non-zero")
        w = _positive("smoothing", self.smoothing)
        _check_spacing("edges", edges, w)
        object.__setattr__(self, "edges", edges)
        object.__setattr__(self, "jumps", jumps)
        object.__setattr__(self, "z0", _finite("z0", self.z0))
        object.__setattr__(self, "smoothing", w)

    def height_derivatives(self, x):
        """(h, h', h'') of the smoothed steps at ``x``."""
        x = np.asarray(x, dtype=float)
        h = np.full(x.shape, self.z0)
        dh = np.zeros(x.shape)
        ddh = np.zeros(x.shape)
        # every edge's smoothed step in one call (elementwise: the same values as edge by
        # edge), summed in edge order
        s, ds, dds = _smooth_step(x[..., None] - np.asarray(self.edges), self.smoothing)
        for i, j in enumerate(self.jumps):
            h = h + j * s[..., i]
            dh = dh + j * ds[..., i]
            ddh = ddh + j * dds[..., i]
        return h, dh, ddh

    def height(self, x):
        """Height h(x) of the smoothed steps."""
        return self.height_derivatives(x)[0]

    def levels(self) -> list[tuple[float, float, float]]:
        """Constant pieces ``(x_start, x_end, height)`` (infinite ends as +-inf)."""
        bounds = [-math.inf, *self.edges, math.inf]
        out, z = [], self.z0
        for i in range(len(bounds) - 1):
            out.append((bounds[i], bounds[i + 1], z))
            if i < len(self.jumps):
                z += self.jumps[i]
        return out

    def _register(self, add):
        pieces = self.levels()
        base = min(z for _, _, z in pieces)
        add.half_space(base)
        x0, x1 = add.x_range
        for a, b, z in pieces:
            if z <= base:
                continue
            a, b = max(a, x0), min(b, x1)
            if b > a:
                add.box_profile(a, b, z, bottom=base - add.depth)


@dataclass(frozen=True)
class Wall(Surface):
    """Vertical wall at x = ``x``; ``facing`` is the outward normal, "+x" or "-x".

    phi = x - x_w for a wall facing +x (free side x > x_w), x_w - x for one
    facing -x. Drake geometry: a box of ``thickness`` behind the face,
    spanning ``z_range`` and the terrain width.
    """

    x: float
    facing: str
    thickness: float = 0.1
    z_range: tuple[float, float] = (-0.5, 2.5)

    def __post_init__(self):
        object.__setattr__(self, "x", _finite("x", self.x))
        if self.facing not in ("+x", "-x"):
            raise ValueError(f"facing must be '+x' or '-x', got {self.facing!r}")
        object.__setattr__(self, "thickness", _positive("thickness", self.thickness))
        zr = _finite_tuple("z_range", self.z_range)
        if len(zr) != 2 or zr[1] <= zr[0]:
            raise ValueError(f"z_range must be (z_min, z_max) with z_min < z_max, got {self.z_range!r}")
        object.__setattr__(self, "z_range", zr)

    @property
    def _sign(self) -> float:
        return 1.0 if self.facing == "+x" else -1.0

    def phi(self, p):
        """Signed distance of points ``p`` (..., 3) to the wall, positive on the free side."""
        p = _points(p)
        return self._sign * (p[..., 0] - self.x)

    def grad(self, p):
        """Gradient of :meth:`phi`: the wall's normal (±1, 0, 0)."""
        p = _points(p)
        g = np.zeros(p.shape)
        g[..., 0] = self._sign
        return g

    def hessian(self, p):
        """Hessian of :meth:`phi`: zero (..., 3, 3)."""
        p = _points(p)
        return np.zeros(p.shape + (3,))

    def _register(self, add):
        s = self._sign
        cx = self.x - s * 0.5 * self.thickness
        z0, z1 = self.z_range
        add.box(
            center=(cx, 0.0, 0.5 * (z0 + z1)),
            size=(self.thickness, add.width, z1 - z0),
            pitch=0.0,
            rgba=(0.6, 0.45, 0.3, 1.0),
        )


# ----------------------------------------------------------------------------- Drake registration
class _GeometryAdder:
    """Registers shapes for one surface on the world body of a MultibodyPlant."""

    def __init__(self, plant, surface_name: str, props, terrain: "Terrain"):
        self.plant = plant
        self.name = surface_name
        self.props = props
        self.x_range = terrain.x_range
        self.width = terrain.width
        self.depth = terrain.depth
        self.rgba = terrain.rgba
        self.ids: list = []
        self._count = 0

    def _next(self) -> str:
        self._count += 1
        return f"terrain_{self.name}_{self._count}"

    def _add(self, pose, shape, visual_pose, visual_shape, rgba) -> None:
        world = self.plant.world_body()
        name = self._next()
        gid = self.plant.RegisterCollisionGeometry(world, pose, shape, name, self.props)
        self.ids.append(gid)
        self.plant.RegisterVisualGeometry(
            world, visual_pose, visual_shape, name + "_visual", np.asarray(rgba or self.rgba, dtype=float)
        )

    def half_space(self, z: float) -> None:
        from pydrake.geometry import Box, HalfSpace
        from pydrake.math import RigidTransform

        x0, x1 = self.x_range
        pose = HalfSpace.MakePose(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, z]))
        vis = RigidTransform([0.5 * (x0 + x1), 0.0, z - 0.5 * self.depth])
        # Meshcat does not draw HalfSpace: a visual box stands in for it.
        self._add(pose, HalfSpace(), vis, Box(x1 - x0, self.width, self.depth), None)

    def box(self, center, size, pitch: float, rgba=None) -> None:
        from pydrake.geometry import Box
        from pydrake.math import RigidTransform, RotationMatrix

        pose = RigidTransform(RotationMatrix.MakeYRotation(pitch), np.asarray(center, dtype=float))
        shape = Box(*size)
        self._add(pose, shape, pose, shape, rgba)

    def box_profile(self, a: float, b: float, z_top: float, bottom: float) -> None:
        self.box(
            center=(0.5 * (a + b), 0.0, 0.5 * (z_top + bottom)),
            size=(b - a, self.width, z_top - bottom),
            pitch=0.0,
        )

    def polyline(self, xs: np.ndarray, zs: np.ndarray) -> None:
        """One tilted box per segment, its top face on the chord (xs[i], zs[i]) -> (xs[i+1], zs[i+1])."""
        for xa, za, xb, zb in zip(xs[:-1], zs[:-1], xs[1:], zs[1:]):
            length = math.hypot(xb - xa, zb - za)
            if length <= 0.0:
                continue
            alpha = math.atan2(zb - za, xb - xa)
            up = np.array([-math.sin(alpha), 0.0, math.cos(alpha)])
            mid = np.array([0.5 * (xa + xb), 0.0, 0.5 * (za + zb)])
            # Box x axis along the chord: R_y(-alpha) maps x_hat to (cos a, 0, sin a).
            self.box(center=mid - 0.5 * self.depth * up, size=(length, self.width, self.depth), pitch=-alpha)


# ----------------------------------------------------------------------------- terrain
@dataclass(frozen=True)
class Terrain:
    """A set of named surfaces plus the extent of their Drake geometry.

    Attributes:
        surfaces: surface name -> Surface (read-only mapping).
        x_range: x extent (m) of finite geometry (profiles, visual boxes).
        width: y extent (m) of the geometry, centred on y = 0.
        depth: thickness (m) of boxes below a surface.
        rgba: default colour of the terrain's visual geometry.
    """

    surfaces: Mapping[str, Surface]
    x_range: tuple[float, float] = (-5.0, 5.0)
    width: float = 4.0
    depth: float = 0.5
    rgba: tuple[float, float, float, float] = (0.45, 0.5, 0.45, 1.0)

    def __post_init__(self):
        if not isinstance(self.surfaces, Mapping) or not self.surfaces:
            raise ValueError("surfaces must be a non-empty mapping name -> Surface")
        surfaces = {}
        for name, s in self.surfaces.items():
            if not isinstance(name, str) or not name:
                raise ValueError(f"surfaces: surface names must be non-empty strings, got {name!r}")
            if not isinstance(s, Surface):
                raise ValueError(f"surfaces[{name!r}] must be a Surface, got {type(s).__name__}")
            surfaces[name] = s
        object.__setattr__(self, "surfaces", MappingProxyType(surfaces))
        xr = _finite_tuple("x_range", self.x_range)
        if len(xr) != 2 or xr[1] <= xr[0]:
            raise ValueError(f"x_range must be (x_min, x_max) with x_min < x_max, got {self.x_range!r}")
        object.__setattr__(self, "x_range", xr)
        object.__setattr__(self, "width", _positive("width", self.width))
        object.__setattr__(self, "depth", _positive("depth", self.depth))
        rgba = _finite_tuple("rgba", self.rgba)
        if len(rgba) != 4 or not all(0.0 <= c <= 1.0 for c in rgba):
            raise ValueError(f"rgba must be 4 numbers in [0, 1], got {self.rgba!r}")
        object.__setattr__(self, "rgba", rgba)

    @property
    def names(self) -> tuple[str, ...]:
        """Surface names, in insertion order."""
        return tuple(self.surfaces)

    def surface(self, name: str) -> Surface:
        """The surface called ``name`` (ValueError listing the known names otherwise)."""
        try:
            return self.surfaces[name]
        except (KeyError, TypeError):
            raise ValueError(
                f"surface: unknown surface name {name!r}; known: {', '.join(self.names)}"
            ) from None

    def __getitem__(self, name: str) -> Surface:
        return self.surface(name)

    def __contains__(self, name: object) -> bool:
        return name in self.surfaces

    def phi(self, name: str, p: np.ndarray) -> np.ndarray:
        """Shorthand for ``self.surface(name).phi(p)``."""
        return self.surface(name).phi(p)

    def add_to_plant(
        self,
        plant,
        friction: float,
        *,
        point_stiffness: float | None = None,
        hunt_crossley_dissipation: float | None = None,
    ) -> dict[str, tuple]:
        """Register every surface as collision + visual geometry on the world body.

        Args:
            plant: an unfinalized MultibodyPlant registered with a SceneGraph.
            friction: Coulomb friction coefficient (static = dynamic).
            point_stiffness: point-contact stiffness (N/m); None keeps Drake's default.
            hunt_crossley_dissipation: Hunt-Crossley dissipation (s/m); None keeps the default.

        Returns:
            surface name -> tuple of the collision GeometryIds registered for it.
        """
        from pydrake.geometry import AddContactMaterial, ProximityProperties
        from pydrake.multibody.plant import CoulombFriction

        mu = _positive("friction", friction)
        if point_stiffness is not None:
            point_stiffness = _positive("point_stiffness", point_stiffness)
        if hunt_crossley_dissipation is not None:
            hunt_crossley_dissipation = _finite("hunt_crossley_dissipation", hunt_crossley_dissipation)
            if hunt_crossley_dissipation < 0.0:
                raise ValueError("hunt_crossley_dissipation must be >= 0")
        if plant.is_finalized():
            raise ValueError("plant must not be finalized before adding terrain")
        if not plant.geometry_source_is_registered():
            raise ValueError("plant must be registered with a SceneGraph to add terrain geometry")
        out: dict[str, tuple] = {}
        for name, surface in self.surfaces.items():
            props = ProximityProperties()
            kwargs: dict[str, Any] = {"friction": CoulombFriction(mu, mu)}
            if point_stiffness is not None:
                kwargs["point_stiffness"] = point_stiffness
            if hunt_crossley_dissipation is not None:
                kwargs["dissipation"] = hunt_crossley_dissipation
            AddContactMaterial(properties=props, **kwargs)
            adder = _GeometryAdder(plant, name, props, self)
            surface._register(adder)
            out[name] = tuple(adder.ids)
        return out


# ----------------------------------------------------------------------------- factories
def _terrain(surfaces: Mapping[str, Surface], kwargs: dict[str, Any]) -> Terrain:
    return Terrain(dict(surfaces), **kwargs)


def flat(z0: float = 0.0, *, name: str = "ground", **terrain_kwargs) -> Terrain:
    """Flat ground at height ``z0``."""
    return _terrain({name: FlatGround(z0)}, terrain_kwargs)


def sinusoid(
    amplitude: float,
    wavelength: float,
    phase: float = 0.0,
    *,
    z0: float = 0.0,
    segments_per_wavelength: int = 32,
    name: str = "ground",
    **terrain_kwargs,
) -> Terrain:
    """Sinusoidal ground z = z0 + amplitude sin(2 pi x / wavelength + phase)."""
    return _terrain(
        {name: SinusoidalGround(amplitude, wavelength, phase, z0, segments_per_wavelength)},
        terrain_kwargs,
    )


def piecewise_linear(
    breakpoints: Sequence[float],
    slopes: Sequence[float],
    *,
    z0: float = 0.0,
    smoothing: float = 0.05,
    name: str = "ground",
    **terrain_kwargs,
) -> Terrain:
    """Piecewise linear ground (ramps); see :class:`PiecewiseLinearGround`."""
    return _terrain(
        {name: PiecewiseLinearGround(tuple(breakpoints), tuple(slopes), z0, smoothing)}, terrain_kwargs
    )


def stairs(
    height: float,
    depth: float,
    count: int,
    x_start: float,
    *,
    z0: float = 0.0,
    smoothing: float = 0.02,
    name: str = "ground",
    **terrain_kwargs,
) -> Terrain:
    """``count`` steps of rise ``height`` (negative: going down) and tread ``depth``.

    The first riser is at ``x_start``; the top tread extends to the end of the terrain.
    """
    height = _finite("height", height)
    if height == 0.0:
        raise ValueError("height must be non-zero")
    depth = _positive("depth", depth)
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise ValueError(f"count must be a positive integer, got {count!r}")
    x_start = _finite("x_start", x_start)
    edges = tuple(x_start + k * depth for k in range(int(count)))
    return _terrain({name: StepGround(edges, (height,) * int(count), z0, smoothing)}, terrain_kwargs)


def box_step(
    x_start: float,
    height: float,
    *,
    length: float | None = None,
    z0: float = 0.0,
    smoothing: float = 0.02,
    name: str = "ground",
    **terrain_kwargs,
) -> Terrain:
    """A step of ``height`` starting at ``x_start``; a box of ``length`` if given, else endless."""
    x_start = _finite("x_start", x_start)
    height = _finite("height", height)
    if height == 0.0:
        raise ValueError("height must be non-zero")
    if length is None:
        edges, jumps = (x_start,), (height,)
    else:
        length = _positive("length", length)
        edges, jumps = (x_start, x_start + length), (height, -height)
    return _terrain({name: StepGround(edges, jumps, z0, smoothing)}, terrain_kwargs)


def wall(
    x: float,
    facing: str,
    *,
    name: str = "wall",
    thickness: float = 0.1,
    z_range: tuple[float, float] = (-0.5, 2.5),
    **terrain_kwargs,
) -> Terrain:
    """A single vertical wall at ``x`` whose free side is ``facing`` ("+x" or "-x")."""
    return _terrain({name: Wall(x, facing, thickness, z_range)}, terrain_kwargs)


def walls(
    x_left: float = -0.5,
    x_right: float = 0.5,
    *,
    thickness: float = 0.1,
    z_range: tuple[float, float] = (-0.5, 2.5),
    **terrain_kwargs,
) -> Terrain:
    """Two facing walls, "left_wall" at ``x_left`` (facing +x), "right_wall" at ``x_right``."""
    x_left = _finite("x_left", x_left)
    x_right = _finite("x_right", x_right)
    if x_right <= x_left:
        raise ValueError(f"x_right must exceed x_left, got x_left={x_left}, x_right={x_right}")
    return _terrain(
        {
            "left_wall": Wall(x_left, "+x", thickness, z_range),
            "right_wall": Wall(x_right, "-x", thickness, z_range),
        },
        terrain_kwargs,
    )


def combine(*terrains: Terrain, **terrain_kwargs) -> Terrain:
    """One terrain holding the surfaces of all ``terrains`` (names must not repeat).

    Geometry extents come from the first terrain unless given in ``terrain_kwargs``.
    """
    if not terrains:
        raise ValueError("terrains: need at least one Terrain")
    surfaces: dict[str, Surface] = {}
    for t in terrains:
        if not isinstance(t, Terrain):
            raise ValueError(f"terrains: expected Terrain objects, got {type(t).__name__}")
        for name, s in t.surfaces.items():
            if name in surfaces:
                raise ValueError(f"terrains: surface name {name!r} appears twice")
            surfaces[name] = s
    first = terrains[0]
    kwargs = dict(x_range=first.x_range, width=first.width, depth=first.depth, rgba=first.rgba)
    kwargs.update(terrain_kwargs)
    return Terrain(surfaces, **kwargs)
