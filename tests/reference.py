"""Independent reference implementations used by the tests (no catjump_opt model code).

* planar chain kinematics written directly with numpy (paper eq. 4-5),
* mass matrix and bias forces of each chain from pinocchio,
* the body constraint and its Jacobian by central finite differences.
"""

from __future__ import annotations

import numpy as np


def chain_points(qc, l):
    """Toe, joints 1-3 and junction of one chain (numpy, eq. 5)."""
    x, y = qc[0], qc[1]
    phi = np.cumsum(qc[2:6])
    pts = [np.array([x, y])]
    for i in range(4):
        pts.append(pts[-1] + l[i] * np.array([np.cos(phi[i]), np.sin(phi[i])]))
    return pts, phi


def body_constraint(q, lF, lR):
    pF, phF = chain_points(q[:6], lF)
    pR, phR = chain_points(q[6:], lR)
    d = pF[4] - pR[4]
    return np.array([d[0], d[1], phF[3] - phR[3] + np.pi])


def body_jacobian(q, lF, lR, h=1e-7):
    return np.column_stack([
        (body_constraint(q + h * e, lF, lR) - body_constraint(q - h * e, lF, lR)) / (2 * h)
        for e in np.eye(12)
    ])


def pinocchio_chain(m, l, a, J, g):
    import pinocchio as pin

    model = pin.Model()
    model.gravity.linear = np.array([0.0, -g, 0.0])
    massless = pin.Inertia(1e-300, np.zeros(3), np.zeros((3, 3)))
    jx = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "x")
    model.appendBodyToJoint(jx, massless, pin.SE3.Identity())
    jy = model.addJoint(jx, pin.JointModelPY(), pin.SE3.Identity(), "y")
    model.appendBodyToJoint(jy, massless, pin.SE3.Identity())
    parent, offset = jy, pin.SE3.Identity()
    for i in range(4):
        j = model.addJoint(parent, pin.JointModelRZ(), offset, f"th{i + 1}")
        model.appendBodyToJoint(
            j, pin.Inertia(m[i], np.array([a[i], 0.0, 0.0]), np.diag([0.0, 0.0, J[i]])),
            pin.SE3.Identity())
        parent = j
        offset = pin.SE3(np.eye(3), np.array([l[i], 0.0, 0.0]))
    return model


def pinocchio_terms(models, q, dq):
    """Block-diagonal M (12x12) and bias C dq + G (12) of both chains from pinocchio."""
    import pinocchio as pin

    M = np.zeros((12, 12))
    h = np.zeros(12)
    for k, model in enumerate(models):
        data = model.createData()
        s = slice(6 * k, 6 * k + 6)
        Mc = pin.crba(model, data, q[s])
        M[s, s] = np.triu(Mc) + np.triu(Mc, 1).T
        h[s] = pin.nonLinearEffects(model, data, q[s], dq[s])
    return M, h
