"""Cold-start initial guess for the jump, from the config alone (no hand tuning).

1. **Key poses.**  The initial crouch (manipulability posture) and, for every contact, a
   touchdown and a lift-off pose solved by small IK problems (:mod:`catjump_opt.jump.poses`):
   the toe at a nominal anchor on its surface (wall: half the roof height; roof: beyond the
   edge by the landing margin; floor: a little ahead of the start), the centre of mass at a
   nominal offset from it and a nominal body angle.
2. **Ballistic flights.**  Between a lift-off pose and the next touchdown pose the centre of
   mass follows the ballistic arc of duration ``T = sqrt(2 |dc| / g)`` (the arc of least launch
   speed, clipped into the phase's duration bounds); joints and body angle interpolate linearly,
   the junction rides along with the centre of mass.
3. **Stances.**  A first double stance holds the crouch at rest, the weight shared by the
   toes.  Cubic Hermite interpolation in the stance's pinned coordinates between its
   touchdown pose, with the post-impact velocity that the impact map gives for the arriving
   flight's velocity, and its lift-off pose, with the velocity closest (least squares) to the
   next flight's start velocity.  With ``[initial] stance_guess = "momentum"`` each single
   stance is then reshaped (:mod:`catjump_opt.jump.stance_guess`) to obey its unactuated
   equation of motion (the angular-momentum balance about the toe) and its friction cone.
4. Torques start at zero; accelerations are the derivatives of the interpolated velocities;
   impulses are those of the impact map.
"""

from __future__ import annotations

import math

import numpy as np

from catjump_opt.jump.links import START_ACCEL_SCALE
from catjump_opt.jump.phases import n_torque_states
from catjump_opt.jump.poses import PoseTarget, solve_pose
from catjump_opt.jump.problem import JumpProblem
from catjump_opt.model.coordinates import redundant_to_minimal, redundant_to_pinned
from catjump_opt.ocp.guess import Guess, PhaseGuess


def _np(v) -> np.ndarray:
    return np.array(v, dtype=float).ravel()


def _hermite(a, b, va, vb, T):
    """Cubic Hermite from (a, va) to (b, vb) over duration T: s -> (pos, vel, acc)."""
    a, b, va, vb = (np.asarray(v, dtype=float) for v in (a, b, va, vb))

    def ev(s):
        s = float(s)
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        d00, d10 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1
        d01, d11 = -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
        e00, e10, e01, e11 = 12 * s - 6, 6 * s - 4, -12 * s + 6, 6 * s - 2
        pos = h00 * a + h10 * T * va + h01 * b + h11 * T * vb
        vel = (d00 * a + d10 * T * va + d01 * b + d11 * T * vb) / T
        acc = (e00 * a + e10 * T * va + e01 * b + e11 * T * vb) / T**2
        return pos, vel, acc

    return ev


def _mid(lo, hi, default):
    return float(np.clip(default, lo, hi))


def _targets(problem: JumpProblem, k: int, qm_prev: np.ndarray):
    """(touchdown, lift-off) pose targets of stance phase k (touchdown None for k = 0)."""
    cfg = problem.config
    env = cfg.env
    pm = problem.phases[k]
    joints = tuple(qm_prev[3:9])
    surface, toe = pm.config.surface, pm.view.pinned
    direction = np.asarray(cfg.initial["direction"], dtype=float)
    direction = direction / np.linalg.norm(direction)
    if k == _first_single(problem):
        q0 = problem.q0
        anchor = q0[6:8] if toe == "R" else q0[0:2]
        com0 = _np(problem.views["minimal"].com(redundant_to_minimal(q0, cfg.robot), []))
        th_dir = math.atan2(direction[1], direction[0])
        lift = PoseTarget(toe, tuple(anchor), tuple(com0 + 0.08 * direction),
                          0.5 * (math.pi + th_dir), joints)
        return None, lift
    if surface == "wall":
        anchor = (env.wall_x, env.floor_y + 0.5 * (env.roof_y - env.floor_y))
        td = PoseTarget(toe, anchor, (anchor[0] + 0.12, anchor[1] + 0.06), 1.75, joints)
        lo = PoseTarget(toe, anchor, (anchor[0] + 0.06, anchor[1] + 0.16), 1.75, joints)
        return td, lo
    if surface == "roof":
        anchor = (env.wall_x - cfg.landing_margin - 0.03, env.roof_y)
        td = PoseTarget(toe, anchor, (anchor[0] + 0.08, anchor[1] + 0.10), 2.6, joints)
        return td, td
    # floor landing: a little ahead of the start
    x0 = problem.q0[6] if toe == "R" else problem.q0[0]
    anchor = (x0 - 0.1, env.floor_y)
    td = PoseTarget(toe, anchor, (anchor[0] - 0.08, anchor[1] + 0.14), 2.6, joints)
    return td, td


def initial_guess(problem: JumpProblem) -> Guess:
    """The cold-start :class:`~catjump_opt.ocp.guess.Guess` described in the module docstring."""
    cfg = problem.config
    g = cfg.robot.g
    minimal = problem.views["minimal"]
    phases = problem.phases
    qm_start = _np(redundant_to_minimal(problem.q0, cfg.robot))

    # 1. key poses of every stance: (touchdown qm, lift-off qm)
    poses = []
    qm_prev = qm_start
    for k, pm in enumerate(phases):
        if pm.config.is_flight:
            poses.append(None)
            continue
        if pm.is_double:  # the crouch, held
            poses.append((qm_start, qm_start, None, None))
            continue
        td_t, lo_t = _targets(problem, k, qm_prev)
        td = qm_start if td_t is None else solve_pose(minimal, cfg, td_t, x0=qm_prev)
        lo = solve_pose(minimal, cfg, lo_t, x0=td) if lo_t is not td_t else td
        poses.append((td, lo, td_t, lo_t))
        qm_prev = lo

    def com(qm):
        return _np(minimal.com(qm, []))

    # 2. flights: ballistic arcs between the neighbouring stances' poses
    flights = {}
    for k, pm in enumerate(phases):
        if not pm.config.is_flight:
            continue
        a = poses[k - 1][1]
        b = poses[k + 1][0]
        ca_, cb_ = com(a), com(b)
        lo_T, hi_T = pm.config.duration
        T = _mid(lo_T, hi_T, math.sqrt(2 * np.linalg.norm(cb_ - ca_) / g))
        gv = np.array([0.0, -g])
        v0 = (cb_ - ca_ - 0.5 * gv * T**2) / T
        flights[k] = (a, b, ca_, cb_, v0, T)

    guesses: dict[str, PhaseGuess] = {}
    links: dict[str, np.ndarray] = {}
    for k, pm in enumerate(phases):
        if pm.config.is_flight:
            a, b, ca_, cb_, v0, T = flights[k]
            gv = np.array([0.0, -g])

            def x_of(s, a=a, b=b, ca_=ca_, cb_=cb_, v0=v0, T=T, gv=gv):
                t = s * T
                c = ca_ + v0 * t + 0.5 * gv * t**2
                dc = v0 + gv * t
                off = (a[0:2] - ca_) * (1 - s) + (b[0:2] - cb_) * s
                doff = ((b[0:2] - cb_) - (a[0:2] - ca_)) / T
                q = np.concatenate([c + off, a[2:] + (b[2:] - a[2:]) * s])
                dq = np.concatenate([dc + doff, (b[2:] - a[2:]) / T])
                return np.concatenate([q, dq])

            z = np.concatenate([gv, np.zeros(7)])
            guesses[pm.name] = PhaseGuess(x=x_of, u=np.zeros(6), z=z, T=T)
            continue
        td, lo, td_t, lo_t = poses[k]
        view = pm.view
        if pm.is_double:  # at rest in the crouch, the weight shared by the toes
            qp_a, anchor = _pinned(view, minimal, td)
            lam = np.array([0.0, -0.5 * cfg.robot.mass * g])
            lo_T, hi_T = pm.config.duration
            guesses[pm.name] = PhaseGuess(
                x=np.concatenate([qp_a, np.zeros(view.n)]), u=np.zeros(6),
                z=np.concatenate([np.zeros(view.n), lam, np.zeros(4)]),
                p={"X": float(anchor[0]), "Y": float(anchor[1])},
                T=_mid(lo_T, hi_T, 0.1))
            continue
        qp_a, anchor = _pinned(view, minimal, td)
        qp_b, _ = _pinned(view, minimal, lo)
        dq_a = np.zeros(view.n)
        dq_b = np.zeros(view.n)
        if k + 1 < len(phases):  # lift-off velocity = the next flight's start velocity
            dq_b = np.linalg.lstsq(_pinned_to_minimal_jacobian(view, qp_b, anchor),
                                   _flight_velocity(flights[k + 1], 0.0, g), rcond=None)[0]
        if k > 0 and phases[k - 1].config.is_flight:  # post-impact velocity: the impact map
            dqm_plus, impulse = _impact(minimal, td, _flight_velocity(flights[k - 1], 1.0, g),
                                        view.pinned)
            dq_a = np.linalg.lstsq(_pinned_to_minimal_jacobian(view, qp_a, anchor), dqm_plus,
                                   rcond=None)[0]
            links[f"impact_{pm.name}"] = impulse
        lo_T, hi_T = pm.config.duration
        T = _mid(lo_T, hi_T, 0.2 if k == _first_single(problem) else 0.1)
        u_of = np.zeros(6)
        if cfg.initial.get("stance_guess", "hermite") == "momentum":
            from catjump_opt.jump.stance_guess import fit_stance

            fit = fit_stance(pm, cfg, qp_a, dq_a, qp_b, dq_b, anchor, T,
                             last=k == len(phases) - 1,
                             fixed_start=not (k > 0 and phases[k - 1].config.is_flight))
            T = fit.T

            def ev(s, fit=fit):
                return fit.evaluate(s)[:3]

        else:
            ev = _hermite(qp_a, qp_b, dq_a, dq_b, T)
        if f"impact_{pm.name}" in links and cfg.impact_start_forces:  # start accelerations
            links[f"impact_{pm.name}"] = np.concatenate(
                [links[f"impact_{pm.name}"], ev(0.0)[2] / START_ACCEL_SCALE])

        def x_of(s, ev=ev):
            pos, vel, _ = ev(s)
            return np.concatenate([pos, vel])

        def z_of(s, ev=ev):
            return ev(s)[2]

        guesses[pm.name] = PhaseGuess(x=x_of, u=u_of, z=z_of,
                                      p={"X": float(anchor[0]), "Y": float(anchor[1])}, T=T)
    nt = n_torque_states(cfg)
    if nt:  # torques as states start at zero, their rates too
        guesses = {k: _with_torque_states(v, nt) for k, v in guesses.items()}
    return Guess(phases=guesses, links=links)


def _first_single(problem: JumpProblem) -> int:
    """Index of the first single stance (the push): 1 after a double stance, else 0."""
    return 1 if problem.phases[0].is_double else 0


def _with_torque_states(g: PhaseGuess, nt: int) -> PhaseGuess:
    x = g.x
    if callable(g.u) and callable(x):  # torques of the guess (stance_guess = "momentum")
        return PhaseGuess(x=lambda s, x=x, u=g.u: np.concatenate([x(s), u(s)]),
                          u=np.zeros(6), z=g.z, p=g.p, T=g.T)
    if not callable(x):
        return PhaseGuess(x=np.concatenate([x, np.zeros(nt)]), u=np.zeros(6), z=g.z, p=g.p,
                          T=g.T)
    return PhaseGuess(x=lambda s, x=x: np.concatenate([x(s), np.zeros(nt)]), u=np.zeros(6),
                      z=g.z, p=g.p, T=g.T)


def _flight_velocity(flight, s: float, g: float) -> np.ndarray:
    """Minimal-coordinate velocity (9,) of the ballistic flight guess at normalised time s."""
    a, b, ca_, cb_, v0, T = flight
    dc = v0 + np.array([0.0, -g]) * s * T
    doff = ((b[0:2] - cb_) - (a[0:2] - ca_)) / T
    return np.concatenate([dc + doff, (b[2:] - a[2:]) / T])


def _pinned_to_minimal_jacobian(view, qp, anchor) -> np.ndarray:
    """d q_minimal / d q_pinned (9 x 7) at ``qp`` (the velocity map is linear in dq_p)."""
    from catjump_opt.jump.links import pinned_to_minimal

    f = pinned_to_minimal(view)
    return np.column_stack([_np(f(qp, e, anchor)[1]) for e in np.eye(view.n)])


def _impact(minimal, qm, dqm_minus, chain):
    """Post-impact minimal velocity and world impulse of toe ``chain`` (no-slip impact)."""
    from catjump_opt.jump.links import toe_jacobian_minimal

    M = np.array(minimal.M(qm, []))
    J = np.array(toe_jacobian_minimal(minimal, chain)(qm)[1])
    K = np.block([[M, -J.T], [J, np.zeros((2, 2))]])
    sol = np.linalg.solve(K, np.concatenate([M @ dqm_minus, np.zeros(2)]))
    return sol[:9], sol[9:]


def _pinned(view, minimal, qm):
    qp, anchor = redundant_to_pinned(view.pinned, _np(minimal.to_redundant(qm, [])))
    return _np(qp), _np(anchor)
