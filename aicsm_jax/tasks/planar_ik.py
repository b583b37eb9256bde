"""Exact inverse kinematics of a planar 3-link arm with workspace and limit checks.

The three joints turn about one common axis (the LWR4+'s A2, A4, A6 turn about
the world y axis and move the flange in the x-z plane). Positions in the plane
are ``p = (x, z)`` in metres; angles are in radians, measured from +z towards
+x (the sense of a right-handed rotation about +y), so a link at cumulative
angle ``a`` points along ``(sin a, cos a)``. The tool point sits ``l3`` along
the last link, whose angle ``phi = q1 + q2 + q3`` is the tool's orientation
(``phi = 0``: tool axis straight up, e.g. an upright cup).

Nothing is assumed reachable. :func:`inverse` clamps a target outside the
annulus ``|l1 - l2| <= |wrist - base| <= l1 + l2`` radially onto it, clips the
joints to their limits, and reports how far the reached pose is from the
requested one, so a task can flag and penalise the target.

Written for one target; vmap over time or batch at the call site.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from aicsm_jax._types import Array


@jax.tree_util.register_static
@dataclasses.dataclass(frozen=True, kw_only=True)
class PlanarArm:
    """Static geometry of a planar 3-link arm.

    Attributes:
      base: (x, z) of the first joint axis, metres.
      lengths: (l1, l2, l3): joint 1 to joint 2, joint 2 to joint 3, joint 3 to
        the tool point along the tool axis, metres.
      q_low, q_high: joint limits, radians.
      elbow: +1 or -1, the sign of the second joint angle (which of the two
        exact solutions is taken).
      margin: the target is kept this far (metres) inside the annulus so the
        arm never reaches its singular, fully stretched or folded pose.
    """

    base: tuple[float, float]
    lengths: tuple[float, float, float]
    q_low: tuple[float, float, float]
    q_high: tuple[float, float, float]
    elbow: int = 1
    margin: float = 1e-3

    def __post_init__(self):
        if len(self.base) != 2 or len(self.lengths) != 3:
            raise ValueError(
                f"base must have 2 and lengths 3 entries, got {self.base}, "
                f"{self.lengths}"
            )
        if len(self.q_low) != 3 or len(self.q_high) != 3:
            raise ValueError(
                f"q_low and q_high must have 3 entries, got {self.q_low}, {self.q_high}"
            )
        if min(self.lengths[:2]) <= 0 or self.lengths[2] < 0:
            raise ValueError(f"link lengths must be > 0 (l3 >= 0), got {self.lengths}")
        if any(lo >= hi for lo, hi in zip(self.q_low, self.q_high, strict=False)):
            raise ValueError(f"need q_low < q_high, got {self.q_low}, {self.q_high}")
        if self.elbow not in (1, -1):
            raise ValueError(f"elbow must be +1 or -1, got {self.elbow}")
        l1, l2, _ = self.lengths
        if not 0 <= self.margin < min(l1, l2):
            raise ValueError(
                f"margin must lie in [0, {min(l1, l2)}), got {self.margin}"
            )

    @property
    def r_min(self) -> float:
        """Smallest admissible base-to-wrist distance, metres."""
        l1, l2, _ = self.lengths
        return abs(l1 - l2) + self.margin

    @property
    def r_max(self) -> float:
        """Largest admissible base-to-wrist distance, metres."""
        l1, l2, _ = self.lengths
        return l1 + l2 - self.margin


class IKResult(NamedTuple):
    """Joint angles for one target and how well they reach it."""

    q: Array  # (3,) joint angles within the limits, rad
    pos_error: Array  # () |FK(q) - p|, metres (0 when the target is reachable)
    ang_error: Array  # () |phi(q) - phi|, rad (0 unless a joint limit clipped)
    reachable: Array  # () bool: inside the workspace and the joint limits


def forward(arm: PlanarArm, q: Array) -> tuple[Array, Array]:
    """Returns the tool point (x, z) (2,) in metres and the tool angle phi ().

    Args:
      arm: geometry.
      q: (3,) joint angles, rad.
    """
    l1, l2, l3 = arm.lengths
    a1 = q[0]
    a2 = a1 + q[1]
    a3 = a2 + q[2]
    x = arm.base[0] + l1 * jnp.sin(a1) + l2 * jnp.sin(a2) + l3 * jnp.sin(a3)
    z = arm.base[1] + l1 * jnp.cos(a1) + l2 * jnp.cos(a2) + l3 * jnp.cos(a3)
    return jnp.stack([x, z]), a3


def inverse(arm: PlanarArm, p: Array, phi: Array) -> IKResult:
    """Returns joint angles that put the tool point at p with orientation phi.

    Exact two-link solution for the wrist (``p - l3 (sin phi, cos phi)``), then
    ``q3 = phi - q1 - q2``. Unreachable wrists are moved radially onto the
    admissible annulus; joints are clipped to their limits; the errors say how
    far the result is from the request.

    Args:
      arm: geometry.
      p: (2,) tool point (x, z), metres.
      phi: () tool angle, rad.

    Returns:
      IKResult.
    """
    l1, l2, l3 = arm.lengths
    p = jnp.asarray(p)
    phi = jnp.asarray(phi, p.dtype)
    base = jnp.asarray(arm.base, p.dtype)
    w = p - l3 * jnp.stack([jnp.sin(phi), jnp.cos(phi)]) - base
    r = jnp.sqrt(jnp.sum(w**2) + 1e-24)
    r_c = jnp.clip(r, arm.r_min, arm.r_max)
    w_c = w * (r_c / r)
    cos_b = (r_c**2 - l1**2 - l2**2) / (2.0 * l1 * l2)
    q2 = arm.elbow * jnp.arccos(jnp.clip(cos_b, -1.0, 1.0))
    q1 = jnp.arctan2(w_c[0], w_c[1]) - jnp.arctan2(
        l2 * jnp.sin(q2), l1 + l2 * jnp.cos(q2)
    )
    # Wrap q1 into (-pi, pi] so limits apply to the principal angle.
    q1 = jnp.arctan2(jnp.sin(q1), jnp.cos(q1))
    q3 = phi - q1 - q2
    q3 = jnp.arctan2(jnp.sin(q3), jnp.cos(q3))
    q = jnp.stack([q1, q2, q3])
    q_c = jnp.clip(q, jnp.asarray(arm.q_low, p.dtype), jnp.asarray(arm.q_high, p.dtype))
    p_reached, phi_reached = forward(arm, q_c)
    pos_error = jnp.sqrt(jnp.sum((p_reached - p) ** 2))
    d_phi = phi_reached - phi
    ang_error = jnp.abs(jnp.arctan2(jnp.sin(d_phi), jnp.cos(d_phi)))
    reachable = (r >= arm.r_min) & (r <= arm.r_max) & jnp.all(q == q_c)
    return IKResult(
        q=q_c, pos_error=pos_error, ang_error=ang_error, reachable=reachable
    )
