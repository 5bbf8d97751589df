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
* sliding (Coulomb) contacts (``sliding=True``; default ``False``: the paper's no-slip
  model): a pinned toe sticks (both toe coordinates held) or slides (mode label tag
  ``~left``/``~right`` on the floor and the roof, ``~down``/``~up`` on the wall, e.g.
  ``'R:wall~up'``: only the normal coordinate held, friction force ``-mu s f_n`` along the
  tangent, ``s`` the sign of the tangential velocity along ``surface_tangent``, +x on the
  floor and roof, -y on the wall).  Guards: stick -> slide on the cone margin
  ``mu f_n - |f_t|`` (direction -1, fire on entry), slide -> stick or reversal on ``s v_t``
  (direction -1), slide -> free on ``f_n`` (the lift-off guard), a sliding toe leaving its
  face (``edge:``; over the roof's or the wall's outer edge: released; into the floor-wall
  corner: terminal).  Every transition and every impact picks the consistent contact set
  (:func:`_select_contacts`); an impact whose no-slip impulse leaves the friction cone is a
  sliding impact.  The sliding modes are built on first use (``HybridSystem.lazy``);
* optionally (``friction_check=True``, the no-slip model only) a terminal slip guard on the
  friction-cone margin.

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

import itertools
import re
from collections.abc import Callable, Mapping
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
    slide_ident,
)
from catjump_opt.sim.integrators import FastCall
from catjump_opt.sim.projection import build_projection, constraint_residuals
from catjump_opt.sim.system import Guard, HybridSystem, Mode, Reset

NQ = 12
NX = 24
NU = 6

#: Mode-label tags of a sliding toe: ``SLIDE_TAG[surface][sign]``, the world direction of its
#: tangential velocity (``sign`` along ``surface_tangent``: +x on the floor and the roof, -y on
#: the wall).  Words, so that labels stay valid CasADi names once ':', '+', '~' become '_'.
SLIDE_TAG = {"floor": {1: "right", -1: "left"}, "roof": {1: "right", -1: "left"},
             "wall": {1: "down", -1: "up"}}
#: A pinned toe whose tangential speed is below this [m/s] may stick (at an impact or a
#: velocity reversal); above it, it can only keep sliding or lift off.
STICK_SPEED = 1e-7
#: A released toe with a normal velocity below this [m/s] sits on its surface (it must not
#: accelerate into it).
REST_SPEED = 1e-9


def all_contact_modes() -> tuple[ContactMode, ...]:
    """The 16 contact modes (flight first)."""
    opts = (None, *SURFACES)
    return tuple(ContactMode(F=f, R=r) for f in opts for r in opts)


@dataclass(frozen=True)
class ContactState:
    """A simulator mode: the contact set and the sliding direction of each pinned toe.

    Parameters
    ----------
    mode : ContactMode
        Which surface each toe is pinned to.
    slide : tuple of (chain, sign)
        The sliding toes, ``sign = +1 / -1`` the sign of the toe's tangential velocity along
        ``surface_tangent(surface)``; toes not listed stick.
    """

    mode: ContactMode = field(default_factory=ContactMode)
    slide: tuple[tuple[str, int], ...] = ()

    def __post_init__(self) -> None:
        d = {c: sg for c, sg in self.slide if sg}
        for c, sg in d.items():
            if c not in CHAINS or self.mode.surface(c) is None:
                raise ConfigError("mode", f"sliding toe {c!r} is not pinned in {self.mode.label}")
            if sg not in (-1, 0, 1):
                raise ConfigError("mode", f"slide sign of toe {c} must be +1 or -1, got {sg!r}")
        object.__setattr__(self, "slide", tuple((c, d[c]) for c in CHAINS if d.get(c)))

    def sign(self, chain: str) -> int:
        """``+1 / -1`` for a sliding toe, ``0`` for a sticking or free one."""
        return dict(self.slide).get(chain, 0)

    @property
    def label(self) -> str:
        """``ContactMode.label`` with the slide tags, e.g. ``'F:roof+R:wall~up'``."""
        if not self.mode.contacts:
            return "flight"
        return "+".join(f"{c}:{s}" + (f"~{SLIDE_TAG[s][self.sign(c)]}" if self.sign(c) else "")
                        for c, s in self.mode.contacts)

    @property
    def ident(self) -> str:
        return slide_ident(self.mode, dict(self.slide))

    def with_toe(self, chain: str, surface: str | None, sign: int = 0) -> ContactState:
        """A copy with toe ``chain`` pinned to ``surface`` (sliding with ``sign``) or free."""
        d = dict(self.slide)
        d[chain] = sign if surface is not None else 0
        return ContactState(self.mode.with_contact(chain, surface), tuple(d.items()))


_TOKEN = re.compile(r"([FR]):(floor|wall|roof)(?:~(left|right|up|down))?")
_TAG_RE = re.compile(r"~(left|right|up|down)")


def parse_mode_label(label: str) -> ContactState:
    """The :class:`ContactState` of a mode label (``'flight'``, ``'R:wall'``, ``'R:wall~up'``,
    ``'F:roof~left+R:wall'``...); :class:`ConfigError` naming the label if it is not one."""
    if label == "flight":
        return ContactState()
    kw, slide = {}, []
    for c, s, tag in _TOKEN.findall(label):
        kw[c] = s
        signs = {w: sg for sg, w in SLIDE_TAG[s].items()}
        if tag and tag not in signs:
            raise ConfigError("mode", f"unknown contact mode {label!r}: toe {c} cannot slide "
                              f"{tag} on the {s}")
        if tag:
            slide.append((c, signs[tag]))
    try:
        st = ContactState(ContactMode(**kw), tuple(slide))
    except (ValueError, TypeError):
        st = None
    if st is None or st.label != label:
        raise ConfigError("mode", f"unknown contact mode {label!r} (expected e.g. 'flight', "
                          "'R:floor', 'F:roof+R:wall', 'R:wall~-')")
    return st


def contact_label(label: str) -> str:
    """The contact-set label of a mode label: slide tags removed (``'R:wall~up' -> 'R:wall'``).

    A toe sliding on a surface is *on* that surface (e.g. for the tracker's phases and the
    ``landed`` judgement).
    """
    return _TAG_RE.sub("", label)


def all_contact_states() -> tuple[ContactState, ...]:
    """Every mode: the 16 sticking ones (flight first), then every sliding combination (84)."""
    out = []
    for cm in all_contact_modes():
        pinned = [c for c, _ in cm.contacts]
        for signs in itertools.product((0, 1, -1), repeat=len(pinned)):
            out.append(ContactState(cm, tuple(zip(pinned, signs, strict=True))))
    return tuple(sorted(out, key=lambda st: bool(st.slide)))


def _contact_rows(q, mode: ContactMode, env: Environment, slide: Mapping[str, int] | None = None):
    """Position residual and Jacobian rows of the pinned toes (fore first, [x, y] each).

    The normal row's residual is the gap to the surface; the tangential row's residual is
    zero (the toe's tangential coordinate is held by the position step, its velocity is still
    constrained), matching the model's ``J_v``.  With ``slide``: the rows of
    :func:`~catjump_opt.sim.fast_dynamics.contact_rows` (sticking toes first, then one normal
    gap row per sliding toe).
    """
    rows, slide_rows = [], []
    slide = slide or {}
    for chain, surface in mode.contacts:
        o = CHAIN_OFFSET[chain]
        x_c, y_c = q[o], q[o + 1]
        if slide.get(chain):
            gap = x_c - env.wall_x if surface == "wall" else \
                y_c - (env.floor_y if surface == "floor" else env.roof_y)
            slide_rows.append(gap)
        elif surface == "floor":
            rows += [0 * x_c, y_c - env.floor_y]
        elif surface == "roof":
            rows += [0 * x_c, y_c - env.roof_y]
        else:
            rows += [x_c - env.wall_x, 0 * y_c]
    return rows + slide_rows


@dataclass(frozen=True)
class _Parts:
    """The CasADi Functions of every contact state, built on first use and cached.

    The cache (a dict owned by one :class:`RobotHybrid`) maps ``(kind, ContactState)`` to
    Functions and ``FastCall``s.
    """

    model: RobotModel
    dynamics: str
    kernels: SchurKernels
    n_projection_iter: int
    project: bool
    friction_check: bool
    sliding: bool
    cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def env(self) -> Environment:
        return self.model.env

    def _get(self, kind: str, st: ContactState, build: Callable[[], object]):
        key = (kind, st)
        if key not in self.cache:
            self.cache[key] = build()
        return self.cache[key]

    def fd(self, st: ContactState) -> ca.Function:
        """``(q, dq, tau) -> (ddq, lam_b, lam_v)`` of a state (sliding toes: always SX)."""
        if not st.slide and self.dynamics == "model":
            return self._get("fd", st, lambda: self.model.forward_dynamics(st.mode))
        return self._get("fd", st, lambda: forward_dynamics_sx(
            self.model, st.mode, self.kernels, dict(st.slide)))

    def impact(self, st: ContactState) -> ca.Function:
        """``(q, dq-) -> (dq+, Lambda_b, Lambda_v)``: sticking (and sliding) impact map."""
        if not st.slide and self.dynamics == "model":
            return self._get("impact", st, lambda: self.model.impact(st.mode))
        return self._get("impact", st, lambda: impact_sx(
            self.model, st.mode, self.kernels, dict(st.slide)))

    def fast(self, kind: str, st: ContactState):
        """The :class:`~catjump_opt.sim.integrators.FastCall` of ``fd`` or ``impact`` (numpy in
        and out without DM conversions, ~5-15 us instead of ~40-100 us per call)."""
        def build():
            f = getattr(self, kind)(st)
            try:
                return FastCall(f)
            except ValueError:  # pragma: no cover - sparse outputs: plain calls
                return lambda *a: [np.array(v).ravel() for v in f(*a)]
        return self._get(f"fast_{kind}", st, build)

    def projection(self, st: ContactState) -> ca.Function:
        """``x -> x`` onto the constraints of ``st``."""
        def build():
            residual = self._residual(st)
            if self.dynamics == "sx" or st.slide:
                return projection_sx(self.model, st.mode, residual, self.n_projection_iter,
                                     self.kernels, dict(st.slide))
            Jv = ca.DM(self.model.contact_jacobian(st.mode))
            return build_projection(NQ, self.model.M, residual,
                                    lambda qq: ca.vertcat(self.model.Jb(qq), Jv),
                                    n_iter=self.n_projection_iter, name=f"project_{st.ident}")
        return self._get("project", st, build)

    def drift(self, st: ContactState) -> ca.Function:
        """``x -> (position drift, velocity drift)`` of the constraints of ``st``."""
        def build():
            from catjump_opt.sim.fast_dynamics import contact_rows
            Jc = ca.DM(contact_rows(self.model, st.mode, dict(st.slide)).J)
            return constraint_residuals(NQ, self._residual(st),
                                        lambda qq: ca.vertcat(self.model.Jb(qq), Jc),
                                        name=f"drift_{st.ident}")
        return self._get("drift", st, build)

    def _residual(self, st: ContactState):
        env, model, slide = self.env, self.model, dict(st.slide)

        def residual(qq):
            return ca.vertcat(model.Cb(qq), *_contact_rows(qq, st.mode, env, slide))
        return residual

    def mode(self, st: ContactState) -> Mode:
        """The simulator :class:`Mode` of ``st``."""
        sym = ca.SX if self.dynamics == "sx" else ca.MX
        x = sym.sym("x", NX)
        u = sym.sym("u", NU)
        q, dq = x[:NQ], x[NQ:]
        dyn = ca.Function(f"dyn_{st.ident}", [x, u], [ca.vertcat(dq, self.fd(st)(q, dq, u)[0])])
        return Mode(st.label, dyn, self.guards(st, x, u),
                    project=self.projection(st) if self.project else None,
                    stiff=friction_solve_sx(self.model, st.mode, self.kernels, dict(st.slide)),
                    control_label=st.mode.label if st.slide else None)

    def guards(self, st: ContactState, x, u) -> tuple[Guard, ...]:
        """Touchdown, lift-off (and slip / edge) guards of ``st`` (see the module docstring).

        The sticking modes' guards come first in the order of the no-slip model; the
        stick -> slide guards are appended.
        """
        env, cm = self.env, st.mode
        q, dq = x[:NQ], x[NQ:]
        guards, extra = [], []
        for chain in CHAINS:
            o = CHAIN_OFFSET[chain]
            s = cm.surface(chain)
            if s is None:
                floor = ca.Function(f"gap_{chain}_floor", [x, u], [x[o + 1] - env.floor_y])
                block = ca.Function(f"gap_{chain}_block", [x, u],
                                    [ca.fmax(x[o] - env.wall_x, x[o + 1] - env.roof_y)])
                guards.append(Guard(f"touchdown:{chain}:floor", floor, -1,
                                    st.with_toe(chain, "floor").label,
                                    _touchdown_reset(self, st, chain, "floor"),
                                    kind="touchdown"))
                guards.append(Guard(f"touchdown:{chain}:block", block, -1,
                                    st.with_toe(chain, "wall").label,
                                    _touchdown_reset(self, st, chain, None),
                                    kind="touchdown"))
                continue
            lam_v = self.fd(st)(q, dq, u)[2]
            i = [c for c, _ in cm.contacts].index(chain)
            n, t_ = surface_normal(s), surface_tangent(s)
            fn = -(n[0] * lam_v[2 * i] + n[1] * lam_v[2 * i + 1])
            guards.append(Guard(f"liftoff:{chain}:{s}",
                                ca.Function(f"fn_{chain}_{s}", [x, u], [fn]), -1,
                                st.with_toe(chain, None).label,
                                _liftoff_reset(self, st, chain) if self.sliding else None,
                                kind="liftoff", fire_on_entry=True))
            ft = -(t_[0] * lam_v[2 * i] + t_[1] * lam_v[2 * i + 1])
            margin = env.mu(s) * fn - ca.fabs(ft)
            if self.friction_check:
                guards.append(Guard(f"slip:{chain}:{s}",
                                    ca.Function(f"slip_{chain}_{s}", [x, u], [margin]), -1,
                                    None, None, terminal=True, kind="slip"))
            if not self.sliding:
                continue
            sg = st.sign(chain)
            if sg == 0:
                # not fire_on_entry: every reset into a sticking mode has chosen a consistent
                # set, or a wedged contact when none exists (_choose), which must not slip
                # again at once
                extra.append(Guard(f"slip:{chain}:{s}",
                                   ca.Function(f"cone_{chain}_{s}", [x, u], [margin]), -1,
                                   None, _transition_reset(self, st, chain), kind="slip",
                                   resample=False))
            else:
                v_t = t_[0] * dq[o] + t_[1] * dq[o + 1]
                extra.append(Guard(f"stick:{chain}:{s}",
                                   ca.Function(f"vt_{chain}_{s}", [x, u], [sg * v_t]), -1,
                                   None, _transition_reset(self, st, chain), kind="stick",
                                   resample=False))
                extra.extend(self._edge_guards(st, chain, s, x, u))
        return tuple(guards + extra)

    def _edge_guards(self, st: ContactState, chain: str, s: str, x, u) -> list[Guard]:
        """A sliding toe reaching the end of its face: over the roof's edge (``x_c = wall_x``)
        or the wall's top (``y_c = roof_y``): released; into the wall-floor corner: terminal."""
        env, o = self.env, CHAIN_OFFSET[chain]
        free = st.with_toe(chain, None).label
        xc, yc = x[o], x[o + 1]
        if s == "roof":
            ends = [("edge", env.wall_x - xc, free)]
        elif s == "wall":
            ends = [("edge", env.roof_y - yc, free), ("corner", yc - env.floor_y, None)]
        else:
            ends = [("corner", xc - env.wall_x, None)]
        return [Guard(f"{kind}:{chain}:{s}", ca.Function(f"{kind}_{chain}_{s}", [x, u], [g]),
                      -1, nxt, None, terminal=nxt is None, kind="edge")
                for kind, g, nxt in ends]


@dataclass(frozen=True)
class RobotHybrid:
    """The robot's hybrid system and helpers.  Build with :func:`build_robot_hybrid`.

    Attributes
    ----------
    model : RobotModel
        The plant model (its ``params`` may differ from the controller's: model mismatch).
    system : HybridSystem
        Modes labelled by ``ContactState.label`` (the 16 sticking ones built up front, the
        sliding ones on first use).
    modes : Mapping
        ``label -> ContactMode`` of the 16 sticking modes (read-only).
    """

    model: RobotModel
    system: HybridSystem
    modes: Mapping[str, ContactMode] = field(repr=False)
    _parts: _Parts = field(repr=False, compare=False)

    @property
    def params(self) -> RobotParams:
        return self.model.params

    @property
    def env(self) -> Environment:
        return self.model.env

    def contact_state(self, label: str | ContactMode | ContactState) -> ContactState:
        """The :class:`ContactState` of a mode label (sticking or sliding)."""
        if isinstance(label, ContactState):
            return label
        if isinstance(label, ContactMode):
            return ContactState(label)
        return parse_mode_label(label)

    def contact_mode(self, label: str | ContactMode | ContactState) -> ContactMode:
        """The :class:`ContactMode` (contact set) of a mode label or state; a sliding toe
        counts as pinned to its surface."""
        if isinstance(label, ContactMode):
            return label
        if isinstance(label, str) and label in self.modes:
            return self.modes[label]
        return self.contact_state(label).mode

    def label(self, mode: str | ContactMode | ContactState) -> str:
        return self.contact_state(mode).label

    @staticmethod
    def state(q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``x = [q; dq]`` (24,)."""
        return np.concatenate([np.asarray(q, float).ravel(), np.asarray(dq, float).ravel()])

    def consistent_state(self, x: np.ndarray, mode: str | ContactMode | ContactState,
                         tol: float = 1e-12, max_iter: int = 20) -> np.ndarray:
        """Project ``x`` onto the constraints of ``mode`` until the drift is below ``tol``.

        Raises :class:`ConfigError` if the Gauss-Newton projection does not converge (e.g. a
        toe far from the surface it is said to be pinned to).
        """
        st = self.contact_state(mode)
        proj, drift = self._parts.projection(st), self._parts.drift(st)
        x = np.asarray(x, float).ravel()
        if x.size != NX:
            raise ConfigError("x0", f"expected {NX} elements [q; dq], got {x.size}")
        for _ in range(max_iter):
            x = np.array(proj(x)).ravel()
            dp, dv = (float(v) for v in drift(x))
            if max(dp, dv) < tol:
                return x
        raise ConfigError("x0", f"state cannot be projected onto mode {st.label!r} constraints "
                          f"(drift {dp:.3g} m, {dv:.3g} m/s after {max_iter} iterations)")

    def drift(self, x: np.ndarray, mode: str | ContactMode | ContactState) -> tuple[float, float]:
        """``(position drift [m or rad], velocity drift)`` of the mode's constraints."""
        return tuple(float(v) for v in self._parts.drift(self.contact_state(mode))(x))

    def forward_dynamics(self, x: np.ndarray, u: np.ndarray,
                         mode: str | ContactMode | ContactState
                         ) -> tuple[np.ndarray, np.ndarray]:
        """``(ddq (12,), lam_v (2k,))`` of ``mode`` at ``x`` under ``u`` (world force on the
        pinned toes ``-lam_v``, two components per toe, sliding toes included)."""
        out = self._parts.fast("fd", self.contact_state(mode))(x[:NQ], x[NQ:], u)
        return np.array(out[0]).ravel(), np.array(out[2]).ravel()

    def contact_forces(self, x: np.ndarray, u: np.ndarray,
                       mode: str | ContactMode | ContactState) -> dict[str, tuple[float, float]]:
        """``{chain: (f_n, f_t)}`` [N]: normal and tangential world force on each pinned toe.

        The tangent is ``surface_tangent(surface)`` (the normal rotated by -90 degrees).  For
        a sliding toe ``f_t = -mu s f_n``.
        """
        st = self.contact_state(mode)
        lam_v = self.forward_dynamics(x, u, st)[1]
        out = {}
        for i, (chain, surface) in enumerate(st.mode.contacts):
            f = -lam_v[2 * i: 2 * i + 2]
            out[chain] = _nt(f, surface)
        return out

    def normal_forces(self, x: np.ndarray, u: np.ndarray,
                      mode: str | ContactMode | ContactState) -> dict[str, float]:
        """Normal force [N] on each pinned toe (``>= 0`` pushes), ``{chain: f_n}``."""
        return {c: fn for c, (fn, _) in self.contact_forces(x, u, mode).items()}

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
    sliding: bool = False,
) -> RobotHybrid:
    """Build the robot's hybrid system.

    Parameters
    ----------
    params, env : RobotParams, Environment
        Plant parameters (default Table 2) and the environment (friction ``env.mu(surface)``).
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
        (``model.forward_dynamics`` / ``model.impact``) in the sticking modes (the sliding
        modes always use the SX form).  Both are the same equations.
    friction_check : bool
        The no-slip model with a terminal guard ``slip:<chain>:<surface>`` per pinned toe on
        the Coulomb cone margin ``mu f_n - |f_t|`` (direction -1): the run stops, with status
        ``terminal_event``, where the no-slip assumption stops holding.  Only crossings during
        a stance are seen, not a contact that starts outside the cone.  Not with
        ``sliding=True``.
    sliding : bool
        ``True``: Coulomb sliding contacts (module docstring; the tracker's plant,
        ``RunSettings.sliding``).  ``False`` (default): the paper's no-slip contacts (a
        touchdown with no consistent no-slip contact set raises :class:`SimulationError`),
        bit for bit the model before sliding existed.
    """
    if dynamics not in DYNAMICS:
        raise ConfigError("sim.dynamics", f"expected one of {DYNAMICS}, got {dynamics!r}")
    if isinstance(n_projection_iter, bool) or not isinstance(n_projection_iter, int) \
            or n_projection_iter < 0:
        raise ConfigError("sim.n_projection_iter",
                          f"expected an integer >= 0, got {n_projection_iter!r}")
    if sliding and friction_check:
        raise ConfigError("sim.friction_check", "the terminal slip guard belongs to the no-slip "
                          "model; with sliding=True toes slide instead (set sliding=False)")
    model = model or build_robot_model(params or RobotParams(), env or Environment())
    parts = _Parts(model, dynamics, SchurKernels(), n_projection_iter, project,
                   friction_check, bool(sliding))
    states = all_contact_states()
    eager = tuple(parts.mode(st) for st in states if not st.slide)
    lazy = {st.label: (lambda st=st: parts.mode(st)) for st in states if st.slide} \
        if sliding else {}
    system = HybridSystem(eager, nx=NX, nu=NU, lazy=MappingProxyType(lazy))
    modes = {m.label: m for m in all_contact_modes()}
    return RobotHybrid(model=model, system=system, modes=MappingProxyType(modes), _parts=parts)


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


def _nt(v: np.ndarray, surface: str) -> tuple[float, float]:
    """Normal and tangential components of a world 2-vector ``v`` on ``surface``."""
    return float(np.dot(surface_normal(surface), v)), float(np.dot(surface_tangent(surface), v))


def _toe_nt(vec: np.ndarray, chain: str, surface: str) -> tuple[float, float]:
    """Normal and tangential components of the toe rows ``vec[o:o+2]`` of a 12-vector."""
    o = CHAIN_OFFSET[chain]
    return _nt(vec[o: o + 2], surface)


def _stick_impact(parts: _Parts, after: ContactMode, xm: np.ndarray):
    """The impact into ``after``: no-slip, or sliding for the toes whose no-slip impulse leaves
    the friction cone (slide sign ``-sign(P_t)``, re-checked until no sticking toe violates
    its cone).  Returns ``(dq+, Lambda_v, slide dict)``."""
    slide: dict[str, int] = {}
    dqp, _, Lam_v = parts.fast("impact", ContactState(after))(xm[:NQ], xm[NQ:])
    if not parts.sliding:
        return dqp, Lam_v, slide
    for _ in range(len(after.contacts)):
        new = {}
        for i, (c, sf) in enumerate(after.contacts):
            if c in slide:
                continue
            P = -Lam_v[2 * i: 2 * i + 2]
            p_n, p_t = _nt(P, sf)
            if p_n > 0.0 and abs(p_t) > parts.env.mu(sf) * p_n:
                new[c] = -1 if p_t > 0 else 1
        if not new:
            break
        slide.update(new)
        st = ContactState(after, tuple(slide.items()))
        dqp, _, Lam_v = parts.fast("impact", st)(xm[:NQ], xm[NQ:])
    return dqp, Lam_v, slide


def _consistent(parts: _Parts, st: ContactState, x: np.ndarray, u: np.ndarray,
                released: Mapping[str, str]) -> bool:
    """Whether contact state ``st`` is consistent at ``x`` under ``u``.

    Sticking toes: ``f_n >= 0`` and inside the cone ``|f_t| <= mu f_n``; sliding toes:
    ``f_n >= 0`` and, at a tangential speed below ``STICK_SPEED``, accelerating along their
    slide sign; ``released`` toes (``{chain: surface}``, at rest on it) not accelerating into
    their surface.  Non-finite dynamics (a Painleve singularity) are inconsistent.
    """
    out = parts.fast("fd", st)(x[:NQ], x[NQ:], u)
    ddq, lam_v = np.asarray(out[0]).ravel(), np.asarray(out[2]).ravel()
    if not (np.all(np.isfinite(ddq)) and np.all(np.isfinite(lam_v))):
        return False
    dq = x[NQ:]
    for i, (c, sf) in enumerate(st.mode.contacts):
        f = -lam_v[2 * i: 2 * i + 2]
        f_n, f_t = _nt(f, sf)
        sg = st.sign(c)
        if f_n < 0.0 or (sg == 0 and abs(f_t) > parts.env.mu(sf) * f_n):
            return False
        if sg != 0 and abs(_toe_nt(dq, c, sf)[1]) <= STICK_SPEED \
                and sg * _toe_nt(ddq, c, sf)[1] < 0.0:
            return False
    for c, sf in released.items():
        v_n = _toe_nt(dq, c, sf)[0]
        if v_n <= REST_SPEED and _toe_nt(ddq, c, sf)[0] < 0.0:
            return False
    return True


def _toe_options(parts: _Parts, pinned: ContactMode, x: np.ndarray, u: np.ndarray
                 ) -> dict[str, list[int | None]]:
    """Candidate states of each pinned toe, in order of preference: ``0`` stick, ``+-1`` slide,
    ``None`` free.  A toe moving tangentially (``|v_t| > STICK_SPEED``) can only slide along
    ``v_t`` or lift off; one at rest may stick, slide opposite to its no-slip tangential force
    first, or lift off."""
    lam_v = np.asarray(parts.fast("fd", ContactState(pinned))(x[:NQ], x[NQ:], u)[2]).ravel()
    opts: dict[str, list[int | None]] = {}
    for i, (c, sf) in enumerate(pinned.contacts):
        v_t = _toe_nt(x[NQ:], c, sf)[1]
        if abs(v_t) > STICK_SPEED:
            opts[c] = [1 if v_t > 0 else -1, None]
            continue
        f_t = float(np.dot(surface_tangent(sf), -lam_v[2 * i: 2 * i + 2]))
        first = -1 if f_t > 0 else 1
        opts[c] = [0, first, -first, None]
    return opts


def _select_contacts(parts: _Parts, pinned: ContactMode, x: np.ndarray, u: np.ndarray,
                     options: Mapping[str, list[int | None]]) -> ContactState | None:
    """The first consistent contact state among the toes' ``options`` (fewest released toes,
    then fewest sliding ones, then the options' order); ``None`` if none is (Painleve)."""
    chains = [c for c, _ in pinned.contacts]
    cands = []
    for combo in itertools.product(*(options[c] for c in chains)):
        n_free = sum(o is None for o in combo)
        n_slide = sum(o not in (None, 0) for o in combo)
        cands.append((n_free, n_slide, combo))
    cands.sort(key=lambda t: (t[0], t[1]))  # stable: the options' order within a class
    for _, _, combo in cands:
        st, released = ContactState(pinned), {}
        for c, o in zip(chains, combo, strict=True):
            if o is None:
                released[c] = pinned.surface(c)
                st = st.with_toe(c, None)
            elif o:
                st = st.with_toe(c, pinned.surface(c), o)
        if _consistent(parts, st, x, u, released):
            return st
    return None


def _jam(parts: _Parts, pinned: ContactMode, x: np.ndarray, u: np.ndarray
         ) -> tuple[ContactState | None, np.ndarray, np.ndarray]:
    """Dynamic jamming: no contact set is consistent while a pinned toe slides.

    The toes are stopped by the no-slip impact map (an impact without collision, Genot &
    Brogliato 1999; its tangential impulse may exceed ``mu`` times the normal one, the price of
    continuing), which also changes the velocity-dependent forces, and the contact set is
    chosen again at rest.  Returns ``(state or None, x+, Lambda_v)``; ``None`` if no toe
    slides or nothing is consistent after the impulse either.
    """
    if not any(abs(_toe_nt(x[NQ:], c, sf)[1]) > STICK_SPEED for c, sf in pinned.contacts):
        return None, x, np.zeros(2 * len(pinned.contacts))
    dqp, _, Lam_v = parts.fast("impact", ContactState(pinned))(x[:NQ], x[NQ:])
    xp = np.concatenate([x[:NQ], dqp])
    return _select_contacts(parts, pinned, xp, u, _toe_options(parts, pinned, xp, u)), xp, \
        np.asarray(Lam_v).ravel()


def _no_slip_release(parts: _Parts, after: ContactMode, xp: np.ndarray, u: np.ndarray
                     ) -> tuple[ContactMode, dict[str, str]]:
    """The paper's rule at once (the no-slip model's choice): a pinned toe that would pull
    lifts off (twice: a release changes the other toe's force)."""
    released: dict[str, str] = {}
    for _ in range(2):
        lam_v = parts.fast("fd", ContactState(after))(xp[:NQ], xp[NQ:], u)[2]
        pulling = [(c, sf) for i, (c, sf) in enumerate(after.contacts)
                   if -np.dot(lam_v[2 * i: 2 * i + 2], surface_normal(sf)) < 0.0]
        if not pulling:
            break
        for c, sf in pulling:
            after = after.with_contact(c, None)
            released[c] = sf
    return after, released


def _sinks(parts: _Parts, cm: ContactMode, x: np.ndarray, u: np.ndarray,
           released: Mapping[str, str]) -> bool:
    """Whether a released toe (at rest on its surface) accelerates into it in mode ``cm``."""
    if not released:
        return False
    ddq = np.asarray(parts.fast("fd", ContactState(cm))(x[:NQ], x[NQ:], u)[0]).ravel()
    return any(_toe_nt(x[NQ:], c, sf)[0] <= REST_SPEED and _toe_nt(ddq, c, sf)[0] < 0.0
               for c, sf in released.items())


def _paradox_error(where: str, pinned: ContactMode, x: np.ndarray, u: np.ndarray,
                   parts: _Parts) -> SimulationError:
    """The error of a state with no consistent contact set."""
    st, rel = _no_slip_release(parts, pinned, x, u)
    detail = ""
    if rel:
        ddq = parts.fast("fd", ContactState(st))(x[:NQ], x[NQ:], u)[0]
        c, sf = next(iter(rel.items()))
        a_n = _toe_nt(np.asarray(ddq).ravel(), c, sf)[0]
        detail = (f": toe {c} on the {sf} would have to pull to stay pinned and accelerates into "
                  f"the {sf} when free (a_n = {a_n:.3g} m/s^2)")
    model = "Coulomb contacts, stick, slide or free: a Painleve case" if parts.sliding else \
        "no-slip contacts"
    return SimulationError(f"no consistent contact set {where} ({model}){detail}")


def _touchdown_reset(parts: _Parts, before: ContactState, chain: str, surface: str | None):
    """Reset of a touchdown of toe ``chain``; ``surface=None``: wall or roof by the active face.

    The other toe joins the impact if it is free, touching a surface and approaching it at the
    same instant (a symmetric landing).  The impact is no-slip unless a toe's no-slip impulse
    leaves its friction cone (then a sliding impact for it).  The post-impact contact set: the
    no-slip model's (every pinned toe that would pull released) if it is consistent
    (:func:`_consistent`, including the cones), otherwise the first consistent one
    (:func:`_select_contacts`); none: :class:`SimulationError`.
    """
    env = parts.env
    other = "R" if chain == "F" else "F"

    def reset(xm: np.ndarray, u: np.ndarray) -> Reset:
        o = CHAIN_OFFSET[chain]
        s = surface
        if s is None:
            s = "wall" if xm[o] - env.wall_x >= xm[o + 1] - env.roof_y else "roof"
        after = before.mode.with_contact(chain, s)
        if after.surface(other) is None:
            s_other = _contact_of(xm, other, env)
            if s_other is not None:
                after = after.with_contact(other, s_other)
        dqp, Lam_v, slid = _stick_impact(parts, after, xm)
        impulse = _world_impulses(after, Lam_v)
        xp = np.concatenate([xm[:NQ], dqp])
        if not slid:
            cm, released = _no_slip_release(parts, after, xp, u)
            if not parts.sliding:
                if _sinks(parts, cm, xp, u, released):
                    raise _paradox_error(f"after touchdown:{chain}", after, xp, u, parts)
                return Reset(xp, impulse, cm.label)
            if _consistent(parts, ContactState(cm), xp, u, released):
                return Reset(xp, impulse, cm.label)
        st, xp, Lam_j = _choose(parts, after, xp, u, {})
        if st is None:
            raise _paradox_error(f"after touchdown:{chain}", after, xp, u, parts)
        return Reset(xp, impulse + _world_impulses(after, Lam_j), st.label)

    return reset


def _transition_reset(parts: _Parts, before: ContactState, chain: str):
    """Reset of a stick -> slide (cone margin zero) or slide -> stick (``v_t`` zero) event of
    toe ``chain``: the state is unchanged; the mode is the first consistent one (the other toe
    first kept as it is)."""
    sg = before.sign(chain)

    def reset(xm: np.ndarray, u: np.ndarray) -> Reset:
        pinned = before.mode
        # the toe is at rest tangentially: stick, slide (opposite to its no-slip force first)
        # or lift off, whichever is consistent with the input applied after the event (it may
        # differ from the one that moved the guard: Guard.resample=False)
        kept = {c: [before.sign(c)] for c, _ in pinned.contacts if c != chain}
        st, xp, Lam_j = _choose(parts, pinned, xm, u, kept)
        if st is None:
            kind = "stick-slip" if sg == 0 else "slip-stick"
            raise _paradox_error(f"at the {kind} transition of toe {chain}", pinned, xm, u, parts)
        return Reset(xp, _world_impulses(pinned, Lam_j) if np.any(Lam_j) else None, st.label)

    return reset


def _liftoff_reset(parts: _Parts, before: ContactState, chain: str):
    """Reset of the lift-off of toe ``chain`` with sliding contacts: the state is unchanged;
    the remaining toe keeps its state if that is consistent, otherwise the first consistent
    one (:func:`_choose`), so that no mode is entered outside the friction cone."""
    def reset(xm: np.ndarray, u: np.ndarray) -> Reset:
        st0 = before.with_toe(chain, None)
        pinned = st0.mode
        if not pinned.contacts:
            return Reset(xm.copy(), None, st0.label)
        kept = {c: [st0.sign(c)] for c, _ in pinned.contacts}
        st, xp, Lam_j = _choose(parts, pinned, xm, u, kept)
        if st is None:
            raise _paradox_error(f"after liftoff:{chain}", pinned, xm, u, parts)
        return Reset(xp, _world_impulses(pinned, Lam_j) if np.any(Lam_j) else None, st.label)

    return reset


def _choose(parts: _Parts, pinned: ContactMode, x: np.ndarray, u: np.ndarray,
            kept: Mapping[str, list[int | None]]
            ) -> tuple[ContactState | None, np.ndarray, np.ndarray]:
    """The contact state after an event of the toes ``pinned``: ``(state, x+, Lambda_v)``.

    In order: the first consistent state with the toes of ``kept`` as they are, the first
    consistent one, after stopping sliding toes by the no-slip impact (:func:`_jam`), and last
    the no-slip model's choice (every pulling toe released) if it is consistent apart from the
    friction cones: a *wedged* contact, held beyond the cone because Coulomb friction admits no
    motion there (a Painleve configuration; rigid contacts jam).  ``state`` is ``None`` only
    when even that fails.
    """
    none = np.zeros(2 * len(pinned.contacts))
    opts = _toe_options(parts, pinned, x, u)
    st = (_select_contacts(parts, pinned, x, u, {**opts, **kept}) if kept else None) \
        or _select_contacts(parts, pinned, x, u, opts)
    if st is not None:
        return st, x, none
    st, xj, Lam = _jam(parts, pinned, x, u)
    if st is not None:
        return st, xj, Lam
    if xj is x:  # no toe was sliding: no impulse
        xj, Lam = x, none
    cm, released = _no_slip_release(parts, pinned, xj, u)
    wedged = ContactState(cm)
    lam_v = np.asarray(parts.fast("fd", wedged)(xj[:NQ], xj[NQ:], u)[2]).ravel()
    pushing = all(np.dot(surface_normal(sf), -lam_v[2 * i: 2 * i + 2]) >= 0.0
                  for i, (_, sf) in enumerate(cm.contacts))
    if pushing and not _sinks(parts, cm, xj, u, released):
        return wedged, xj, Lam
    return None, x, none
