"""Adapter: the full robot (``catjump_opt.model``) as a :class:`HybridSystem`.

State ``x = [q; dq]`` (24,) in the paper's redundant coordinates (eq. 1-3), input
``u = tau`` (6,) the motor torques at joints 2-4 of F then R [N·m].  Modes are the 16 contact
sets :class:`~catjump_opt.model.contact.ContactMode` (each toe free or pinned to the floor, the
wall or the roof), labelled ``ContactMode.label`` (``'flight'``, ``'R:floor'``, ...).

Events (the paper's switching rule, section 2.2):

* touchdown of a free toe on the floor: guard ``y_c - floor_y`` (direction -1);
* touchdown on the wall-and-roof block: guard ``max(x_c - wall_x, y_c - roof_y)`` (the exact
  block clearance, direction -1); the face is the one whose term is active at the crossing
  (wall if ``x_c - wall_x >= y_c - roof_y``, otherwise roof);
* the reset of a touchdown is the model's perfectly inelastic impact map into the new mode
  (eq. 17-19); the other toe joins the same impact if it is free, within ``SIMULTANEOUS_GAP``
  of a surface and approaching it (a symmetric landing, which one-at-a-time events would miss);
  afterwards every pinned toe whose normal force (with the held torque) is negative is
  released at once (so an impact never leaves a pulling contact);
* lift-off of a pinned toe: guard = its normal force ``f_n = -lambda_v . n`` (direction -1,
  reaching zero); the reset is the identity;
* optionally (``friction_check=True``) a terminal slip guard on the friction-cone margin.

Drift: after every step (inside the same CasADi call) the state is projected onto the
constraints of the mode (:func:`catjump_opt.sim.fast_dynamics.projection_sx`, or
:func:`catjump_opt.sim.projection.build_projection` with ``dynamics="model"``):
``n_projection_iter`` (default 1; the per-step drift is ~1e-12, so one quadratically
convergent step reaches round-off) M-metric Gauss-Newton steps on the positions onto
``C_b(q) = 0`` and, for each pinned toe,
``normal gap = 0`` with the tangential toe coordinate kept (``J_v`` selects the toe
coordinates, so the tangential component of the correction is exactly zero), then the
M-orthogonal projection of ``dq`` onto ``J dq = 0`` with ``J = [J_b; J_v]``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import casadi as ca
import numpy as np

from catjump_opt.errors import ConfigError, SimulationError
from catjump_opt.model.contact import CHAINS, ContactMode, surface_normal, surface_tangent
from catjump_opt.model.robot import CHAIN_OFFSET, RobotModel, build_robot_model
from catjump_opt.params import SURFACES, Environment, RobotParams
from catjump_opt.sim.fast_dynamics import (
    SchurKernels,
    forward_dynamics_sx,
    friction_solve_sx,
    impact_sx,
    projection_sx,
)
from catjump_opt.sim.integrators import FastCall
from catjump_opt.sim.projection import build_projection, constraint_residuals
from catjump_opt.sim.system import Guard, HybridSystem, Mode, Reset

NQ = 12
NX = 24
NU = 6


def all_contact_modes() -> tuple[ContactMode, ...]:
    """The 16 contact modes (flight first)."""
    opts = (None, *SURFACES)
    return tuple(ContactMode(F=f, R=r) for f in opts for r in opts)


def _contact_rows(q, mode: ContactMode, env: Environment):
    """Position residual and Jacobian rows of the pinned toes (fore first, [x, y] each).

    The normal row's residual is the gap to the surface; the tangential row's residual is
    zero (the toe's tangential coordinate is held by the position step, its velocity is still
    constrained), matching the model's ``J_v``.
    """
    rows = []
    for chain, surface in mode.contacts:
        o = CHAIN_OFFSET[chain]
        x_c, y_c = q[o], q[o + 1]
        if surface == "floor":
            rows += [0 * x_c, y_c - env.floor_y]
        elif surface == "roof":
            rows += [0 * x_c, y_c - env.roof_y]
        else:
            rows += [x_c - env.wall_x, 0 * y_c]
    return rows


@dataclass(frozen=True)
class RobotHybrid:
    """The robot's hybrid system and helpers.  Build with :func:`build_robot_hybrid`.

    Attributes
    ----------
    model : RobotModel
        The plant model (its ``params`` may differ from the controller's: model mismatch).
    system : HybridSystem
        Modes labelled by ``ContactMode.label``.
    modes : Mapping
        ``label -> ContactMode`` (read-only).
    """

    model: RobotModel
    system: HybridSystem
    modes: Mapping[str, ContactMode] = field(repr=False)
    _fn: Mapping[str, dict] = field(repr=False, compare=False)

    @property
    def params(self) -> RobotParams:
        return self.model.params

    @property
    def env(self) -> Environment:
        return self.model.env

    def contact_mode(self, label: str | ContactMode) -> ContactMode:
        """The :class:`ContactMode` of a mode label (or the mode itself)."""
        if isinstance(label, ContactMode):
            return label
        try:
            return self.modes[label]
        except KeyError:
            raise ConfigError("mode", f"unknown contact mode {label!r}; known: "
                              f"{sorted(self.modes)}") from None

    def label(self, mode: str | ContactMode) -> str:
        return self.contact_mode(mode).label

    @staticmethod
    def state(q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``x = [q; dq]`` (24,)."""
        return np.concatenate([np.asarray(q, float).ravel(), np.asarray(dq, float).ravel()])

    def consistent_state(self, x: np.ndarray, mode: str | ContactMode, tol: float = 1e-12,
                         max_iter: int = 20) -> np.ndarray:
        """Project ``x`` onto the constraints of ``mode`` until the drift is below ``tol``.

        Raises :class:`ConfigError` if the Gauss-Newton projection does not converge (e.g. a
        toe far from the surface it is said to be pinned to).
        """
        label = self.label(mode)
        proj, drift = self._fn["project"][label], self._fn["drift"][label]
        x = np.asarray(x, float).ravel()
        if x.size != NX:
            raise ConfigError("x0", f"expected {NX} elements [q; dq], got {x.size}")
        for _ in range(max_iter):
            x = np.array(proj(x)).ravel()
            dp, dv = (float(v) for v in drift(x))
            if max(dp, dv) < tol:
                return x
        raise ConfigError("x0", f"state cannot be projected onto mode {label!r} constraints "
                          f"(drift {dp:.3g} m, {dv:.3g} m/s after {max_iter} iterations)")

    def drift(self, x: np.ndarray, mode: str | ContactMode) -> tuple[float, float]:
        """``(position drift [m or rad], velocity drift)`` of the mode's constraints."""
        return tuple(float(v) for v in self._fn["drift"][self.label(mode)](x))

    def contact_forces(self, x: np.ndarray, u: np.ndarray,
                       mode: str | ContactMode) -> dict[str, tuple[float, float]]:
        """``{chain: (f_n, f_t)}`` [N]: normal and tangential world force on each pinned toe.

        The tangent is ``surface_tangent(surface)`` (the normal rotated by -90 degrees).
        """
        cm = self.contact_mode(mode)
        lam_v = np.array(self._fn["fd"][cm](x[:NQ], x[NQ:], u)[2]).ravel()
        out = {}
        for i, (chain, surface) in enumerate(cm.contacts):
            f = -lam_v[2 * i: 2 * i + 2]
            out[chain] = (float(f @ surface_normal(surface)), float(f @ surface_tangent(surface)))
        return out

    def normal_forces(self, x: np.ndarray, u: np.ndarray,
                      mode: str | ContactMode) -> dict[str, float]:
        """Normal force [N] on each pinned toe (``>= 0`` pushes), ``{chain: f_n}``."""
        cm = self.contact_mode(mode)
        fd = self._fn["fd"][cm]
        lam_v = np.array(fd(x[:NQ], x[NQ:], u)[2]).ravel()
        out = {}
        for i, (chain, surface) in enumerate(cm.contacts):
            out[chain] = float(-np.dot(lam_v[2 * i: 2 * i + 2], surface_normal(surface)))
        return out

    def energy(self, x: np.ndarray) -> float:
        """Total mechanical energy ``T + V`` [J]."""
        T, V = self.model.energy(x[:NQ], x[NQ:])
        return float(T) + float(V)

    def kinetic_energy(self, x: np.ndarray) -> float:
        return float(self.model.energy(x[:NQ], x[NQ:])[0])


DYNAMICS = ("sx", "model")


def build_robot_hybrid(
    params: RobotParams | None = None,
    env: Environment | None = None,
    model: RobotModel | None = None,
    n_projection_iter: int = 1,
    project: bool = True,
    dynamics: str = "sx",
    friction_check: bool = False,
) -> RobotHybrid:
    """Build the robot's hybrid system.

    Parameters
    ----------
    params, env : RobotParams, Environment
        Plant parameters (default Table 2) and the environment.
    model : RobotModel or None
        Use this model instead of building one from ``params, env``.
    n_projection_iter : int
        Gauss-Newton iterations fused into every step.
    project : bool
        Apply the constraint projection after every step (``False`` only for studies of the
        raw drift).
    dynamics : {"sx", "model"}
        ``"sx"`` (default): the pure-SX Schur-complement form of
        :mod:`catjump_opt.sim.fast_dynamics` for dynamics, guards, projection and impacts
        (fast, JIT-able); ``"model"``: the model's own MX KKT solves
        (``model.forward_dynamics`` / ``model.impact``).  Both are the same equations.
    friction_check : bool
        Add a terminal guard ``slip:<chain>:<surface>`` per pinned toe on the Coulomb cone
        margin ``mu f_n - |f_t|`` (direction -1): the run stops, with status
        ``terminal_event``, where the no-slip assumption stops holding (toes never slide in
        this model).  Only crossings during a stance are seen, not a contact that starts
        outside the cone.
    """
    if dynamics not in DYNAMICS:
        raise ConfigError("sim.dynamics", f"expected one of {DYNAMICS}, got {dynamics!r}")
    if isinstance(n_projection_iter, bool) or not isinstance(n_projection_iter, int) \
            or n_projection_iter < 0:
        raise ConfigError("sim.n_projection_iter",
                          f"expected an integer >= 0, got {n_projection_iter!r}")
    model = model or build_robot_model(params or RobotParams(), env or Environment())
    env = model.env
    modes = {m.label: m for m in all_contact_modes()}
    sym = ca.SX if dynamics == "sx" else ca.MX
    x = sym.sym("x", NX)
    u = sym.sym("u", NU)
    q, dq = x[:NQ], x[NQ:]
    fns: dict[str, dict] = {"project": {}, "drift": {}, "fd": {}, "impact": {}, "fast": {}}
    kernels = SchurKernels()
    for cm in modes.values():
        if dynamics == "sx":
            fns["fd"][cm] = forward_dynamics_sx(model, cm, kernels)
            fns["impact"][cm] = impact_sx(model, cm, kernels)
        else:
            fns["fd"][cm] = model.forward_dynamics(cm)
            fns["impact"][cm] = model.impact(cm)

    def toe_guards(cm: ContactMode) -> list[Guard]:
        guards = []
        for chain in CHAINS:
            o = CHAIN_OFFSET[chain]
            s = cm.surface(chain)
            if s is None:
                floor = ca.Function(f"gap_{chain}_floor", [x, u], [x[o + 1] - env.floor_y])
                block = ca.Function(f"gap_{chain}_block", [x, u],
                                    [ca.fmax(x[o] - env.wall_x, x[o + 1] - env.roof_y)])
                guards.append(Guard(f"touchdown:{chain}:floor", floor, -1,
                                    cm.with_contact(chain, "floor").label,
                                    _touchdown_reset(model, fns, cm, chain, "floor"),
                                    kind="touchdown"))
                guards.append(Guard(f"touchdown:{chain}:block", block, -1,
                                    cm.with_contact(chain, "wall").label,
                                    _touchdown_reset(model, fns, cm, chain, None),
                                    kind="touchdown"))
            else:
                fd = fns["fd"][cm]
                lam_v = fd(q, dq, u)[2]
                i = [c for c, _ in cm.contacts].index(chain)
                n = surface_normal(s)
                fn = -(n[0] * lam_v[2 * i] + n[1] * lam_v[2 * i + 1])
                guards.append(Guard(f"liftoff:{chain}:{s}",
                                    ca.Function(f"fn_{chain}_{s}", [x, u], [fn]), -1,
                                    cm.with_contact(chain, None).label, None, kind="liftoff",
                                    fire_on_entry=True))
                if friction_check:
                    t_ = surface_tangent(s)
                    ft = -(t_[0] * lam_v[2 * i] + t_[1] * lam_v[2 * i + 1])
                    margin = env.mu(s) * fn - ca.fabs(ft)
                    guards.append(Guard(f"slip:{chain}:{s}",
                                        ca.Function(f"slip_{chain}_{s}", [x, u], [margin]), -1,
                                        None, None, terminal=True, kind="slip"))
        return guards

    mode_objs = []
    for label, cm in modes.items():
        fd = fns["fd"][cm]
        dyn = ca.Function(f"dyn_{cm.ident}", [x, u], [ca.vertcat(dq, fd(q, dq, u)[0])])

        Jv = ca.DM(model.contact_jacobian(cm))

        def residual(qq, cm=cm):
            return ca.vertcat(model.Cb(qq), *_contact_rows(qq, cm, env))

        def jacobian(qq, Jv=Jv):
            return ca.vertcat(model.Jb(qq), Jv)

        if dynamics == "sx":
            proj = projection_sx(model, cm, residual, n_iter=n_projection_iter,
                                 kernels=kernels)
        else:
            proj = build_projection(NQ, model.M, residual, jacobian, n_iter=n_projection_iter,
                                    name=f"project_{cm.ident}")
        fns["project"][label] = proj
        fns["drift"][label] = constraint_residuals(NQ, residual, jacobian,
                                                   name=f"drift_{cm.ident}")
        mode_objs.append(Mode(label, dyn, tuple(toe_guards(cm)),
                              project=proj if project else None,
                              stiff=friction_solve_sx(model, cm, kernels)))
    system = HybridSystem(tuple(mode_objs), nx=NX, nu=NU)
    return RobotHybrid(model=model, system=system, modes=MappingProxyType(modes),
                       _fn=MappingProxyType(fns))


def _world_impulses(cm: ContactMode, Lam_v: np.ndarray) -> np.ndarray:
    """World impulses on the toes ``[P_Fx, P_Fy, P_Rx, P_Ry]`` [N·s] (zero for free toes)."""
    out = np.zeros(4)
    for i, (chain, _) in enumerate(cm.contacts):
        j = 0 if chain == "F" else 2
        out[j: j + 2] = -Lam_v[2 * i: 2 * i + 2]
    return out


#: A free toe within this distance of a surface [m] and approaching it when another toe
#: touches down is taken into the same impact (simultaneous contact).
SIMULTANEOUS_GAP = 1e-8


def _contact_of(x: np.ndarray, chain: str, env: Environment) -> str | None:
    """Surface that free toe ``chain`` is touching (within ``SIMULTANEOUS_GAP``) and approaching.

    ``None`` if it is clear of every surface or moving away.
    """
    o = CHAIN_OFFSET[chain]
    px, py, vx, vy = x[o], x[o + 1], x[NQ + o], x[NQ + o + 1]
    if py - env.floor_y <= SIMULTANEOUS_GAP and vy < 0 and px > env.wall_x:
        return "floor"
    a, b = px - env.wall_x, py - env.roof_y
    if max(a, b) <= SIMULTANEOUS_GAP:
        if a >= b and vx < 0:
            return "wall"
        if b > a and vy < 0:
            return "roof"
    return None


def _fast(fns: Mapping, kind: str, cm: ContactMode):
    """The :class:`~catjump_opt.sim.integrators.FastCall` of ``fns[kind][cm]`` (built once;
    numpy in and out without DM conversions, ~5-15 us instead of ~40-100 us per call)."""
    cache = fns["fast"]
    key = (kind, cm)
    if key not in cache:
        try:
            cache[key] = FastCall(fns[kind][cm])
        except ValueError:  # pragma: no cover - sparse outputs: plain calls
            f = fns[kind][cm]
            cache[key] = lambda *a: [np.array(v).ravel() for v in f(*a)]
    return cache[key]


def _touchdown_reset(model: RobotModel, fns: dict, before: ContactMode, chain: str,
                     surface: str | None):
    """Reset of a touchdown of toe ``chain``; ``surface=None``: wall or roof by the active face.

    The other toe joins the impact if it is free, touching a surface and approaching it at the
    same instant (a symmetric landing); then every pinned toe that would pull is released.
    """
    env = model.env
    other = "R" if chain == "F" else "F"

    def reset(xm: np.ndarray, u: np.ndarray) -> Reset:
        o = CHAIN_OFFSET[chain]
        s = surface
        if s is None:
            s = "wall" if xm[o] - env.wall_x >= xm[o + 1] - env.roof_y else "roof"
        after = before.with_contact(chain, s)
        if after.surface(other) is None:
            s_other = _contact_of(xm, other, env)
            if s_other is not None:
                after = after.with_contact(other, s_other)
        dqp, _, Lam_v = _fast(fns, "impact", after)(xm[:NQ], xm[NQ:])
        impulse = _world_impulses(after, Lam_v)
        xp = np.concatenate([xm[:NQ], dqp])
        # the paper's rule at once: a pinned toe that would pull lifts off
        released: dict[str, str] = {}
        for _ in range(2):
            lam_v = _fast(fns, "fd", after)(xp[:NQ], xp[NQ:], u)[2]
            pulling = [(c, sf) for i, (c, sf) in enumerate(after.contacts)
                       if -np.dot(lam_v[2 * i: 2 * i + 2], surface_normal(sf)) < 0.0]
            if not pulling:
                break
            for c, sf in pulling:
                after = after.with_contact(c, None)
                released[c] = sf
        if released:
            # a released toe sits on its surface with no normal velocity: it must not
            # accelerate into it, otherwise no contact set is consistent (it would have to pull
            # to stay, and sinks when free) - a limit of the no-slip contact model
            ddq = _fast(fns, "fd", after)(xp[:NQ], xp[NQ:], u)[0]
            for c, sf in released.items():
                oc = CHAIN_OFFSET[c]
                n = np.array(surface_normal(sf))
                v_n = float(n @ xp[NQ + oc: NQ + oc + 2])
                a_n = float(n @ ddq[oc: oc + 2])
                if v_n <= 1e-9 and a_n < 0.0:
                    raise SimulationError(
                        f"no consistent contact set after touchdown:{chain}: toe {c} on the "
                        f"{sf} would have to pull to stay pinned (no-slip contacts) and "
                        f"accelerates into the {sf} when free (a_n = {a_n:.3g} m/s^2)")
        return Reset(xp, impulse, after.label)

    return reset
