"""Contact modes, surfaces, gaps and the paper's switching rule (section 2.2, Fig. 4).

A contact mode says, for each toe (``F`` fore, ``R`` rear/hind), which surface it is pinned
to: ``'floor'`` (``y = floor_y``), ``'wall'`` (``x = wall_x``) or ``'roof'`` (``y = roof_y``),
or ``None`` when the toe is free.  A pinned toe does not slip (paper assumption (2)).

Sign conventions.  The model follows the paper: ``M ddq + C dq + G = tau - J^T lambda``, so the
force that the environment exerts on a pinned toe, in world axes, is ``f = -lambda_v`` [N].
The *normal force* is ``f . n`` with the outward surface normal ``n`` (floor and roof: +y;
wall: +x, the wall is the right face of the block ``x <= wall_x, y <= roof_y``).  A normal force
>= 0 means the surface pushes.
"""

from __future__ import annotations

from dataclasses import dataclass

from catjump_opt.params import SURFACES, Environment

CHAINS = ("F", "R")


def surface_normal(surface: str) -> tuple[float, float]:
    """Outward unit normal of ``surface`` (points away from the solid)."""
    if surface in ("floor", "roof"):
        return (0.0, 1.0)
    if surface == "wall":
        return (1.0, 0.0)
    raise ValueError(f"unknown surface {surface!r}; expected one of {SURFACES}")


def surface_tangent(surface: str) -> tuple[float, float]:
    """Unit tangent of ``surface`` (normal rotated by -90 degrees)."""
    nx, ny = surface_normal(surface)
    return (ny, -nx)


def surface_gap(surface: str, point, env: Environment):
    """Signed distance of ``point`` (x, y) from the plane of ``surface`` [m].

    Positive on the free side.  For the wall and roof this is the distance to the infinite
    plane; whether the point is beside the wall face or above the roof is checked separately
    (see :func:`block_clearance`).
    """
    if surface == "floor":
        return point[1] - env.floor_y
    if surface == "roof":
        return point[1] - env.roof_y
    if surface == "wall":
        return point[0] - env.wall_x
    raise ValueError(f"unknown surface {surface!r}; expected one of {SURFACES}")


@dataclass(frozen=True)
class ContactMode:
    """Which surface each toe is pinned to (``None``: free).

    Examples
    --------
    ``ContactMode(R='floor')`` is the hind-toe stance, ``ContactMode()`` the flight phase,
    ``ContactMode(F='floor', R='floor')`` the double stance.
    """

    F: str | None = None
    R: str | None = None

    def __post_init__(self) -> None:
        for chain in CHAINS:
            s = getattr(self, chain)
            if s is not None and s not in SURFACES:
                raise ValueError(
                    f"contact mode: toe {chain} on unknown surface {s!r}; "
                    f"expected one of {SURFACES} or None"
                )

    @property
    def contacts(self) -> tuple[tuple[str, str], ...]:
        """``(chain, surface)`` pairs of the pinned toes, fore first."""
        return tuple((c, getattr(self, c)) for c in CHAINS if getattr(self, c) is not None)

    @property
    def n_constraints(self) -> int:
        """Number of contact constraint rows (two per pinned toe)."""
        return 2 * len(self.contacts)

    def surface(self, chain: str) -> str | None:
        return getattr(self, chain)

    @property
    def label(self) -> str:
        """Readable name, e.g. ``'R:floor'``, ``'F:roof+R:wall'`` or ``'flight'``."""
        if not self.contacts:
            return "flight"
        return "+".join(f"{c}:{s}" for c, s in self.contacts)

    @property
    def ident(self) -> str:
        """Identifier-safe name, e.g. ``'R_floor'``, ``'F_roof_R_wall'`` or ``'flight'``."""
        return self.label.replace(":", "_").replace("+", "_")

    def with_contact(self, chain: str, surface: str | None) -> ContactMode:
        """A copy with toe ``chain`` pinned to ``surface`` (or freed with ``None``)."""
        kw = {c: getattr(self, c) for c in CHAINS}
        kw[chain] = surface
        return ContactMode(**kw)


def should_lift_off(normal_force: float) -> bool:
    """Paper's rule: a pinned toe leaves its surface when the normal force would turn negative."""
    return normal_force < 0.0


def is_touchdown(gap: float, gap_rate: float) -> bool:
    """Paper's rule: a free toe touches a surface when its gap closes while approaching."""
    return gap <= 0.0 and gap_rate < 0.0


def block_clearance(point, env: Environment, smoothing: float = 0.0, corner=None):
    """Clearance of ``point`` from the wall-and-roof block ``x <= wall_x, y <= roof_y`` [m].

    The exact clearance ``max(x - wall_x, y - roof_y)`` is >= 0 exactly when the point is
    outside the block.  With ``smoothing = s > 0`` a log-sum-exp is returned instead, shifted so
    that it *under*-estimates the exact value (``smooth <= exact``), hence ``smooth >= 0``
    still guarantees no penetration; it is smooth for gradient-based solvers.  ``corner =
    (wall_x, roof_y)`` (numbers or CasADi symbols) overrides ``env``'s corner.
    """
    import casadi as ca

    wall_x, roof_y = (env.wall_x, env.roof_y) if corner is None else corner
    a = point[0] - wall_x
    b = point[1] - roof_y
    if smoothing <= 0.0:
        return ca.fmax(a, b)
    s = smoothing
    m = ca.fmax(a, b)
    return m + s * ca.log(ca.exp((a - m) / s) + ca.exp((b - m) / s)) - s * ca.log(2.0)
