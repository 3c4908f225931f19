"""Independent reference: equations of motion by automatic differentiation of the Lagrangian.

Generalized coordinates q = (l, theta, phi), l prescribed (l_ddot = u0). The Clohessy-Wiltshire
Lagrangian of a point mass is m [ |v|^2/2 + omega (x v_z - z v_x) + 3/2 omega^2 z^2 ]; the tether
integral over rho in [0, l] is a polynomial of degree 2 in rho, so 2-point Gauss quadrature is exact.
"""
import casadi as ca
import numpy as np


def reference_dynamics(tether_mass=True):
    q, qd = ca.SX.sym("q", 3), ca.SX.sym("qd", 3)
    u, p = ca.SX.sym("u", 4), ca.SX.sym("p", 6)
    l, th, ph = q[0], q[1], q[2]
    m_b, i_b, mu, d, d_m, w = (p[i] for i in range(6))
    if not tether_mass:
        mu = 0
    e = ca.vertcat(ca.cos(th), -ca.sin(th))
    b = ca.vertcat(ca.cos(ph), -ca.sin(ph))

    def lag_point(m, r):
        v = ca.jtimes(r, q, qd)
        return m * (0.5 * ca.dot(v, v) + w * (r[0] * v[1] - r[1] * v[0]) + 1.5 * w**2 * r[1] ** 2)

    lag = lag_point(m_b, l * e + d * b) + 0.5 * i_b * (qd[2] - w) ** 2
    for node in (0.5 - 0.5 / np.sqrt(3), 0.5 + 0.5 / np.sqrt(3)):
        # material point at distance rho = node*l moves radially at l_dot (tether pays out)
        rho = node * l
        r = rho * e
        v = qd[0] * e + rho * qd[1] * ca.vertcat(-ca.sin(th), -ca.cos(th))
        lag += 0.5 * mu * l * (0.5 * ca.dot(v, v) + w * (r[0] * v[1] - r[1] * v[0]) + 1.5 * w**2 * r[1] ** 2)
    dl_dqd = ca.gradient(lag, qd)
    mass = ca.jacobian(dl_dqd, qd)
    rhs = ca.gradient(lag, q) - ca.jacobian(dl_dqd, q) @ qd
    # generalized forces: thrust at B (body frame), attitude couple F_M d_M
    f_orb = ca.vertcat(u[1] * ca.cos(ph) + u[2] * ca.sin(ph), -u[1] * ca.sin(ph) + u[2] * ca.cos(ph))
    gen_force = ca.jacobian(l * e + d * b, q).T @ f_orb + ca.vertcat(0, 0, u[3] * d_m)
    rhs = rhs + gen_force
    # l is prescribed: solve the theta, phi rows with l_ddot = u0
    acc = ca.solve(mass[1:, 1:], rhs[1:] - mass[1:, 0] * u[0])
    xdot = ca.vertcat(qd[0], u[0], qd[1], acc[0], qd[2], acc[1])
    return ca.Function("reference", [ca.vertcat(q[0], qd[0], q[1], qd[1], q[2], qd[2]), u, p], [xdot])
