"""Body parameters of the planar n-link chain (paper, appendix).

The default body is the paper's medium-size leech: n = 18 identical links, total mass
m = 1.1 g, total length l = 107.3 mm, resistive-force drag c_n,i = 0.8 l_i and
c_t,i = 0.1 l_i (N s/m, with l_i the *half*-length of link i, docs/physics.md §3 item 4),
m_i = m / n, l_i = l / (2 n), J_i = m_i l_i^2 / 3 and no joint damping.

All values are SI. Per-link arrays may be given instead of the uniform defaults.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

__all__ = ["BodyParams", "parse_actuated"]

LEECH_MASS = 1.1e-3  # kg, appendix
LEECH_LENGTH = 0.1073  # m, appendix
LEECH_CN_PER_HALF_LENGTH = 0.8  # N s / m^2: c_n,i = 0.8 l_i
LEECH_CT_PER_HALF_LENGTH = 0.1  # N s / m^2: c_t,i = 0.1 l_i


def _per_link(name: str, value, size: int, *, allow_zero: bool = False) -> np.ndarray:
    """Validate a scalar or per-element array and return a read-only float64 array."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    if arr.shape != (size,):
        raise ValueError(f"{name} must be a scalar or an array of shape ({size},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    if allow_zero:
        if np.any(arr < 0):
            raise ValueError(f"{name} must be >= 0 (allowed range [0, inf)), got {arr}")
    elif np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0 (allowed range (0, inf)), got {arr}")
    arr = arr.copy()
    arr.flags.writeable = False
    return arr


def parse_actuated(spec: str | Sequence[int] | None, n_links: int) -> tuple[int, ...]:
    """Turn an actuated-joint specification into a sorted tuple of 0-based joint indices.

    :param spec: ``None`` or ``"all"`` (every joint), ``"odd"`` / ``"even"`` (1-based joint
        numbers 1, 3, 5, ... or 2, 4, ...), a comma-separated string of 1-based joint numbers
        such as ``"1,5,9"``, or a sequence of 0-based indices.
    :param n_links: number of links n; there are n - 1 joints.
    :raises ValueError: for an empty set, an unknown keyword or an index out of range.
    """
    n_joints = n_links - 1
    if spec is None or (isinstance(spec, str) and spec.strip().lower() == "all"):
        return tuple(range(n_joints))
    if isinstance(spec, str):
        s = spec.strip().lower()
        if s == "odd":
            idx = list(range(0, n_joints, 2))
        elif s == "even":
            idx = list(range(1, n_joints, 2))
        else:
            try:
                one_based = [int(tok) for tok in s.split(",") if tok.strip()]
            except ValueError:
                raise ValueError(
                    f"actuated must be 'all', 'odd', 'even' or comma-separated 1-based joint numbers "
                    f"in [1, {n_joints}], got {spec!r}"
                ) from None
            bad = [j for j in one_based if not 1 <= j <= n_joints]
            if bad:
                raise ValueError(f"actuated joint numbers must lie in [1, {n_joints}] (1-based), got {bad}")
            idx = [j - 1 for j in one_based]
    else:
        idx = [int(i) for i in spec]
        bad = [i for i in idx if not 0 <= i < n_joints]
        if bad:
            raise ValueError(f"actuated joint indices must lie in [0, {n_joints - 1}] (0-based), got {bad}")
    idx = sorted(set(idx))
    if not idx:
        raise ValueError(f"actuated must name at least one of the {n_joints} joints, got an empty set")
    return tuple(idx)


@dataclass(frozen=True, eq=False)
class BodyParams:
    """Physical parameters of an n-link planar chain in a resistive-force fluid.

    Scalars give uniform links (the appendix's construction from totals); arrays of length n
    give per-link values (length n - 1 for joint quantities). Unset per-link fields are derived
    from the totals exactly as in the paper's appendix.

    :param n_links: number of links n (>= 2).
    :param total_mass: m in kg, used when ``link_masses`` is not given (m_i = m / n).
    :param total_length: l in m, used when ``half_lengths`` is not given (l_i = l / (2n)).
    :param link_masses: m_i in kg, shape (n,).
    :param half_lengths: l_i in m (half the length of each link), shape (n,).
    :param c_normal: normal drag coefficient c_n,i in N s/m, shape (n,); default 0.8 l_i.
    :param c_tangential: tangential drag coefficient c_t,i in N s/m, shape (n,); default 0.1 l_i.
    :param inertias: J_i in kg m^2 about each link's centre, shape (n,); default m_i l_i^2 / 3.
    :param joint_damping: D_J in N m s/rad, shape (n-1,); default 0.
    :param joint_stiffness: K_J in N m/rad, shape (n-1,); default 0 (set by a nominal posture).
    :param actuated: 0-based indices of the actuated joints (or a spec accepted by
        :func:`parse_actuated`); default all n - 1 joints.
    """

    n_links: int = 18
    total_mass: float = LEECH_MASS
    total_length: float = LEECH_LENGTH
    link_masses: np.ndarray | None = None
    half_lengths: np.ndarray | None = None
    c_normal: np.ndarray | None = None
    c_tangential: np.ndarray | None = None
    inertias: np.ndarray | None = None
    joint_damping: np.ndarray | None = None
    joint_stiffness: np.ndarray | None = None
    actuated: tuple[int, ...] | None = field(default=None)

    def __post_init__(self) -> None:
        n = self.n_links
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
            raise ValueError(f"n_links must be an integer >= 2, got {n!r}")
        object.__setattr__(self, "n_links", int(n))
        for name in ("total_mass", "total_length"):
            val = getattr(self, name)
            if not (np.isscalar(val) and np.isfinite(val) and val > 0):
                raise ValueError(f"{name} must be a finite number > 0 (allowed range (0, inf)), got {val!r}")
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        m = self.link_masses if self.link_masses is not None else self.total_mass / n
        set_("link_masses", _per_link("link_masses", m, n))
        hl = self.half_lengths if self.half_lengths is not None else self.total_length / (2 * n)
        set_("half_lengths", _per_link("half_lengths", hl, n))
        l_i = self.half_lengths
        cn = self.c_normal if self.c_normal is not None else LEECH_CN_PER_HALF_LENGTH * l_i
        set_("c_normal", _per_link("c_normal", cn, n))
        ct = self.c_tangential if self.c_tangential is not None else LEECH_CT_PER_HALF_LENGTH * l_i
        set_("c_tangential", _per_link("c_tangential", ct, n))
        inert = self.inertias if self.inertias is not None else self.link_masses * l_i**2 / 3.0
        set_("inertias", _per_link("inertias", inert, n))
        dj = self.joint_damping if self.joint_damping is not None else 0.0
        set_("joint_damping", _per_link("joint_damping", dj, n - 1, allow_zero=True))
        kj = self.joint_stiffness if self.joint_stiffness is not None else 0.0
        set_("joint_stiffness", _per_link("joint_stiffness", kj, n - 1, allow_zero=True))
        set_("actuated", parse_actuated(self.actuated, n))
        # Totals follow the per-link values when those were given explicitly.
        set_("total_mass", float(self.link_masses.sum()))
        set_("total_length", float(2.0 * self.half_lengths.sum()))

    # ------------------------------------------------------------------ derived sizes
    @property
    def n_joints(self) -> int:
        """Number of joints, n - 1."""
        return self.n_links - 1

    @property
    def n_actuated(self) -> int:
        """Number of actuated joints, the dimension of the torque input u."""
        return len(self.actuated)

    def with_(self, **changes) -> BodyParams:
        """Return a copy with some fields replaced (validated again)."""
        return replace(self, **changes)

    def cache_key(self) -> tuple:
        """A hashable key identifying this body, for caches."""
        arrays = (
            self.link_masses,
            self.half_lengths,
            self.c_normal,
            self.c_tangential,
            self.inertias,
            self.joint_damping,
            self.joint_stiffness,
        )
        return (self.n_links, self.actuated) + tuple(a.tobytes() for a in arrays)

    def __repr__(self) -> str:
        return (
            f"BodyParams(n_links={self.n_links}, total_mass={self.total_mass:.4g} kg, "
            f"total_length={self.total_length:.4g} m, actuated={len(self.actuated)}/{self.n_joints} joints)"
        )
