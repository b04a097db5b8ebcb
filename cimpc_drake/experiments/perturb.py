"""Perturbed initial states of the Monte Carlo experiment (paper Fig. 7).

Sampling happens where the jobs are planned (seeded, so a rerun plans the same
jobs); a job carries its initial state (q0, v0) and the drawn offsets.
"""

from __future__ import annotations

import numpy as np

__all__ = ["HOPPER_RANGES", "QUADRUPED_RANGES", "QUADRUPED_PAIRS", "hopper_start", "quadruped_start", "feet_on_ground"]

#: hopper: offsets to the reference's first configuration (x, z, pitch, leg length), uniform
HOPPER_RANGES = {"base_x": (-0.5, 0.5), "base_z": (0.0, 0.3), "base_pitch": (-0.3, 0.3), "leg_extension": (-0.3, 0.0)}
#: quadruped (start at rest): pitch offset, absolute leg angles (thighs and the A pair's lower legs), x offset, drop height max(0, U[lo, hi])
QUADRUPED_RANGES = {"base_pitch": (0.0, 0.05), "thigh": (0.6, 0.8), "base_x": (-0.2, 0.2), "drop": (-0.3, 0.1)}


def _scaled(lo: float, hi: float, scale: float, centre: float = None) -> tuple[float, float]:
    """The range [lo, hi] widened ``scale`` times about ``centre`` (the unperturbed value)."""
    c = 0.0 if centre is None else centre
    return c + scale * (lo - c), c + scale * (hi - c)


def _check_scale(scale) -> float:
    scale = float(scale)
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be positive, got {scale!r}")
    return scale


def hopper_start(reference, rng: np.random.Generator, scale: float = 1.0,
                 limits: tuple | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """(q0, v0, offsets): the reference's first configuration plus uniform offsets of
    :data:`HOPPER_RANGES` widened ``scale`` times; the reference's first velocity.

    ``limits``: (lower, upper) joint position limits (nq each, ±inf where none), e.g. the
    plant's: a configuration past one is clipped onto it (the robot cannot start there; at
    1.5x the leg range reaches 0.05 m, below the hopper's 0.1 m stop), and ``offsets``
    records the offset actually applied."""
    scale = _check_scale(scale)
    names = ("base_x", "base_z", "base_pitch", "leg_extension")
    off = {n: float(rng.uniform(*_scaled(*HOPPER_RANGES[n], scale))) for n in names}
    q0 = np.array(reference.q[1], dtype=float) + np.array([off[n] for n in names])
    if limits is not None:
        lo, hi = (np.broadcast_to(np.asarray(a, dtype=float), q0.shape) for a in limits)
        clipped = np.clip(q0, lo, hi)
        for i, n in enumerate(names):
            off[n] += float(clipped[i] - q0[i])
        q0 = clipped
    v0 = (np.asarray(reference.q[1]) - np.asarray(reference.q[0])) / reference.h
    return q0, v0, off


def feet_on_ground(model, q: np.ndarray, legs: list[tuple[int, int, int]], height: float = 0.0) -> np.ndarray:
    """Adjust each leg's knee (``legs``: (hip index, knee index, contact index)) so its foot
    sphere touches ``height``: a 1-D root find on the knee angle (bisection between -pi and the
    knee angle that puts the foot lowest, knee bent backwards as in the nominal pose). ValueError when a foot cannot reach."""
    q = np.array(q, dtype=float)
    radius = [c.radius for c in model.contacts]
    for _, knee, c in legs:
        def gap(a):
            q[knee] = a
            return model.contact_positions(q)[c, 2] - radius[c] - height

        # the branch with the knee bent backwards: from -pi up to the knee angle of the lowest
        # foot (lower leg vertical), so a foot that a straight leg would overreach still touches
        grid = np.linspace(-np.pi + 1e-3, 0.0, 64)
        lo, hi = grid[0], grid[int(np.argmin([gap(a) for a in grid]))]
        glo, ghi = gap(lo), gap(hi)
        if glo * ghi > 0:
            raise ValueError(f"foot {model.contacts[c].name!r} cannot touch the ground from this base pose")
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            gm = gap(mid)
            if (gm > 0) == (glo > 0):
                lo, glo = mid, gm
            else:
                hi = mid
        q[knee] = 0.5 * (lo + hi)
    return q


#: the paired legs of the quadruped's start (the reference implementation's Monte Carlo script):
#: one rear and one front leg share the thigh angle and the lower-leg angle that set the hip
#: height ("A", legs 1 and 3); the other two share a thigh angle, their lower legs solved so
#: the foot touches ("B", legs 2 and 4)
QUADRUPED_PAIRS = {"A": (1, 3), "B": (2, 4)}


def quadruped_start(reference, model, rng: np.random.Generator, scale: float = 1.0):
    """(q0, v0, offsets) of the planar quadruped at rest (Fig. 7, bottom), with the paired legs
    of :data:`QUADRUPED_PAIRS`.

    Torso pitch = the reference's + U[0, 0.05]; three absolute angles (from the downward
    vertical, the nominal pose's pi/4) from U[0.6, 0.8]: ``thigh_a`` and ``calf_a`` of legs A
    (thigh forward, lower leg backward: knee = -(thigh_a + calf_a)), ``thigh_b`` of legs B;
    the base is lowered until the lower A foot touches, and every other foot is then put on the
    ground by its knee (:func:`feet_on_ground`). Where a B foot cannot reach the ground with its
    lower leg vertical (only past the paper's ranges: at 1.5x a high stance with a steep B thigh)
    the base is lowered until it does, the A knees then bent further (``offsets["height_from"]``
    says which pair set the height). x offset U[-0.2, 0.2]; then a drop of max(0, U[-0.3, 0.1]) m.
    Ranges are widened ``scale`` times about their unperturbed values (angles about pi/4)."""
    scale = _check_scale(scale)
    names = model.position_names
    ix, iz, ip = names.index("base_x"), names.index("base_z"), names.index("base_pitch")
    legs = {}
    for k in range(1, 5):
        c = [i for i, cp in enumerate(model.contacts) if cp.name == f"foot_{k}"][0]
        legs[k] = (names.index(f"hip_{k}"), names.index(f"knee_{k}"), c)
    q = np.array(reference.q[1], dtype=float)
    ang = lambda: float(rng.uniform(*_scaled(*QUADRUPED_RANGES["thigh"], scale, np.pi / 4)))  # noqa: E731
    dpitch = float(rng.uniform(*_scaled(*QUADRUPED_RANGES["base_pitch"], scale)))
    thigh_a, calf_a, thigh_b = ang(), ang(), ang()  # the reference code's draw order
    dx = float(rng.uniform(*_scaled(*QUADRUPED_RANGES["base_x"], scale)))
    drop = max(0.0, float(rng.uniform(*_scaled(*QUADRUPED_RANGES["drop"], scale))))
    q[ip] = q[ip] + dpitch
    q[ix] = q[ix] + dx
    for k in QUADRUPED_PAIRS["A"]:
        hip, knee, _ = legs[k]
        q[hip] = thigh_a - q[ip]  # relative hip angle of the absolute thigh angle
        q[knee] = -(thigh_a + calf_a)  # lower leg at -calf_a from the vertical
    for k in QUADRUPED_PAIRS["B"]:
        hip, knee, _ = legs[k]
        q[hip] = thigh_b - q[ip]
        q[knee] = -thigh_b  # lower leg vertical: the longest reach of this thigh angle
    radius = np.array([c.radius for c in model.contacts])
    gaps = model.contact_positions(q)[:, 2] - radius
    lower_a = min(gaps[legs[k][2]] for k in QUADRUPED_PAIRS["A"])  # lowering the base more puts an A foot below
    reach_b = max(gaps[legs[k][2]] for k in QUADRUPED_PAIRS["B"])  # lowering it less leaves a B foot in the air
    height_from = "A" if reach_b <= lower_a else "B"
    q[iz] -= max(lower_a, reach_b)
    gaps = model.contact_positions(q)[:, 2] - radius
    touching = min(legs, key=lambda k: abs(gaps[legs[k][2]]))
    q = feet_on_ground(model, q, [legs[k] for k in legs if k != touching])
    q[iz] += drop
    off = {"base_pitch": dpitch, "thigh_a": thigh_a, "calf_a": calf_a, "thigh_b": thigh_b, "base_x": dx,
           "drop": drop, "height_from": height_from}
    return q, np.zeros_like(q), off
