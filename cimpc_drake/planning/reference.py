"""Reference trajectories: the container CI-MPC tracks (paper §IV-F).

Conventions (as the paper's reference code): ``q`` has T + 2 rows — the two
initial configurations then one per step — and step t maps
(q[t], q[t+1], u[t]) to q[t+2]; ``u``, ``gamma``, ``beta`` are impulses over
one step of length ``h``.  A periodic reference (a gait) has a ``stride``:
configuration j + T equals configuration j plus the stride.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Reference"]


def _arr(name: str, v, shape: tuple) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or Inf")
    return a


@dataclass(frozen=True)
class Reference:
    """A reference motion for one robot.

    Attributes:
        robot: registry name of the robot it was made for.
        h: time step (s).
        q: (T + 2, nq) configurations.
        u: (T, nu) input impulses.
        gamma: (T, nc) normal impulses; beta: (T, nc·d) friction impulses.
        stride: (nq,) configuration shift per period for periodic references, or None.
        metadata: free-form dict (terrain, μ, optimiser settings, status, model hash, ...).
    """

    robot: str
    h: float
    q: np.ndarray
    u: np.ndarray
    gamma: np.ndarray
    beta: np.ndarray
    stride: np.ndarray | None = None
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.robot, str) or not self.robot:
            raise ValueError(f"robot must be a non-empty name, got {self.robot!r}")
        if not (isinstance(self.h, (int, float)) and np.isfinite(self.h) and self.h > 0):
            raise ValueError(f"h must be a positive time step, got {self.h!r}")
        q = np.asarray(self.q, dtype=float)
        if q.ndim != 2 or q.shape[0] < 3:
            raise ValueError(f"q must have shape (T + 2, nq) with T >= 1, got {q.shape}")
        T, nq = q.shape[0] - 2, q.shape[1]
        object.__setattr__(self, "q", _arr("q", q, q.shape))
        u = np.asarray(self.u, dtype=float)
        object.__setattr__(self, "u", _arr("u", u, (T, u.shape[-1] if u.ndim == 2 else -1)))
        g = np.asarray(self.gamma, dtype=float)
        object.__setattr__(self, "gamma", _arr("gamma", g, (T, g.shape[-1] if g.ndim == 2 else -1)))
        b = np.asarray(self.beta, dtype=float)
        object.__setattr__(self, "beta", _arr("beta", b, (T, b.shape[-1] if b.ndim == 2 else -1)))
        if self.stride is not None:
            object.__setattr__(self, "stride", _arr("stride", self.stride, (nq,)))
        object.__setattr__(self, "h", float(self.h))

    @property
    def T(self) -> int:
        """Number of knot steps T (q has T + 2 rows)."""
        return self.q.shape[0] - 2

    @property
    def periodic(self) -> bool:
        """Whether the reference repeats with a stride."""
        return self.stride is not None

    @classmethod
    def constant(cls, robot: str, q, T: int, h: float, nu: int, nc: int, d: int, u=None) -> "Reference":
        """A motionless reference: configuration ``q`` held for T steps (e.g. the pushbot upright)."""
        q = np.asarray(q, dtype=float)
        uu = np.zeros((T, nu)) if u is None else np.tile(np.asarray(u, float), (T, 1))
        return cls(robot, h, np.tile(q, (T + 2, 1)), uu, np.zeros((T, nc)), np.zeros((T, nc * d)),
                   stride=np.zeros(q.shape[0]), metadata={"kind": "constant"})

    def q_at(self, j) -> np.ndarray:
        """Configuration(s) at absolute index j (wrapped with the stride when periodic,
        held at the last configuration otherwise)."""
        j = np.asarray(j, dtype=np.int64)
        if self.periodic:
            return self.q[j % self.T] + (j // self.T)[..., None] * self.stride
        return self.q[np.minimum(j, self.T + 1)]

    def u_at(self, k) -> np.ndarray:
        """Input impulse(s) of absolute step k."""
        k = np.asarray(k, dtype=np.int64)
        return self.u[k % self.T] if self.periodic else self.u[np.minimum(k, self.T - 1)]

    # -- files ---------------------------------------------------------------
    def save(self, path) -> Path:
        """Write as .npz (metadata as JSON)."""
        path = Path(path)
        np.savez(path, robot=self.robot, h=self.h, q=self.q, u=self.u, gamma=self.gamma, beta=self.beta,
                 stride=np.array([]) if self.stride is None else self.stride,
                 metadata=json.dumps(self.metadata, sort_keys=True))
        return path

    @classmethod
    def load(cls, path, *, robot: str | None = None) -> "Reference":
        """Read a file written by :meth:`save`; ValueError naming what is wrong."""
        path = Path(path)
        try:
            data = np.load(path, allow_pickle=False)
            fields = {k: data[k] for k in ("robot", "h", "q", "u", "gamma", "beta", "stride", "metadata")}
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            raise ValueError(f"{path}: not a readable reference file (truncated or corrupt? {exc})") from None
        name = str(fields["robot"])
        if robot is not None and name != robot:
            raise ValueError(f"{path}: made for robot {name!r}, not {robot!r}")
        stride = fields["stride"]
        try:
            return cls(name, float(fields["h"]), fields["q"], fields["u"], fields["gamma"], fields["beta"],
                       stride=None if stride.size == 0 else stride, metadata=json.loads(str(fields["metadata"])))
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{path}: invalid reference data: {exc}") from None

    def digest(self) -> str:
        """A short hash of the trajectory data."""
        h = hashlib.sha256()
        for a in (self.q, self.u, self.gamma, self.beta):
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()[:16]
