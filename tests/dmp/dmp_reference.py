"""An independent float64 NumPy implementation of the DMP equations, written as plain loops.

It follows the equations in the docstrings of ``dmp._dmp`` and ``dmp._cartesian`` (Ijspeert
et al. 2013; Hoffmann et al. 2009; Ude et al. 2014), not the JAX code: one time step at a time,
one basis function at a time, with the matrices written out.
"""

import math

import numpy as np


def centers_widths(n, alpha_x, overlap):
    """Centres equally spaced in time, widths from the neighbour overlap (see module docs)."""
    c = np.array([math.exp(-alpha_x * i / (n - 1)) for i in range(n)])
    k2 = 1.0 / (2.0 * math.log(1.0 / overlap))
    sigma2 = k2 / (n - 1) ** 2
    h = np.array([1.0 / (2.0 * sigma2 * alpha_x**2 * ci**2) for ci in c])
    return c, h


def forcing(w, x, c, h):
    """f(x) = x * sum_i psi_i w_i / sum_i psi_i, with the max subtracted for stability."""
    e = -h * (x - c) ** 2
    psi = np.exp(e - e.max())
    return x * (psi @ w) / psi.sum()


def scaling_matrix(variant, y0_demo, g_demo, y0, g, eps):
    """M and the Hoffmann coefficient for a variant."""
    u = g_demo - y0_demo
    un = g - y0
    d = len(u)
    if variant == "original":
        m = np.zeros((d, d))
        for i in range(d):
            ui = u[i] if abs(u[i]) >= eps else math.copysign(eps, u[i]) if u[i] != 0 else eps
            m[i, i] = 1.0 + (un[i] - u[i]) / ui
        return m, 0.0
    if variant == "hoffmann":
        return np.eye(d), 1.0
    return np.eye(d) + np.outer(un - u, u) / max(float(u @ u), eps**2), 0.0


def rollout(
    w, y0_demo, g_demo, tau, y0, g, *, num_steps, dt, variant="scaled", alpha_z=25.0,
    beta_z=6.25, alpha_x=math.log(100.0), overlap=0.05, eps=1e-3, integrator="euler",
    yd0=None, couplings=(),
):  # fmt: skip
    """Integrate the DMP with a Python loop; returns (y, yd, ydd), each (num_steps, D)."""
    w = np.asarray(w, float)
    c, h = centers_widths(w.shape[0], alpha_x, overlap)
    m, sh = scaling_matrix(variant, np.asarray(y0_demo), np.asarray(g_demo), y0, g, eps)
    k = alpha_z * beta_z

    def zdot(t, y, z):
        x = math.exp(-alpha_x * t / tau)
        f = m @ forcing(w, x, c, h)
        acc = alpha_z * (beta_z * (g - y) - z) - sh * k * (g - y0) * x + f
        for cp in couplings:
            acc = acc + cp(y, z)
        return acc / tau

    y = np.array(y0, float)
    z = tau * (np.zeros_like(y) if yd0 is None else np.asarray(yd0, float))
    ys, yds, ydds = [], [], []
    for i in range(num_steps):
        t = i * dt
        a = zdot(t, y, z)
        ys.append(y.copy())
        yds.append(z / tau)
        ydds.append(a / tau)
        if integrator == "euler":
            z = z + dt * a
            y = y + dt * z / tau
        else:
            k1y, k1z = z / tau, a
            k2y, k2z = (z + 0.5 * dt * k1z) / tau, zdot(t + 0.5 * dt, y + 0.5 * dt * k1y,
                                                        z + 0.5 * dt * k1z)  # fmt: skip
            k3y, k3z = (z + 0.5 * dt * k2z) / tau, zdot(t + 0.5 * dt, y + 0.5 * dt * k2y,
                                                        z + 0.5 * dt * k2z)  # fmt: skip
            k4y, k4z = (z + dt * k3z) / tau, zdot(t + dt, y + dt * k3y, z + dt * k3z)
            y = y + dt / 6.0 * (k1y + 2 * k2y + 2 * k3y + k4y)
            z = z + dt / 6.0 * (k1z + 2 * k2z + 2 * k3z + k4z)
    return np.array(ys), np.array(yds), np.array(ydds)


# ---- quaternions (w, x, y, z), written out


def qmul(a, b):
    """Hamilton product."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])  # fmt: skip


def qconj(q):
    """Conjugate."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def qexp(r):
    """Rotation vector -> unit quaternion."""
    t = np.linalg.norm(r)
    if t < 1e-12:
        return np.array([1.0, *(0.5 * r)])
    return np.array([math.cos(t / 2), *(math.sin(t / 2) * r / t)])


def qlog2(q):
    """Unit quaternion -> rotation vector of the shortest rotation (2 log q)."""
    q = q / np.linalg.norm(q)
    if q[0] < 0:
        q = -q
    v = q[1:]
    n = np.linalg.norm(v)
    if n < 1e-12:
        return 2.0 * v
    return 2.0 * math.atan2(n, q[0]) * v / n


def orientation_rollout_euler(
    w, q0_demo, qg_demo, tau, q0, qg, *, num_steps, dt, variant="scaled", alpha_z=25.0,
    beta_z=6.25, alpha_x=math.log(100.0), overlap=0.05, eps=1e-3,
):  # fmt: skip
    """Ude et al. (2014) orientation DMP, Euler: eta += dt*etadot; q = exp(dt/tau*eta) q."""
    c, h = centers_widths(w.shape[0], alpha_x, overlap)
    u_demo = qlog2(qmul(qg_demo, qconj(q0_demo)))
    u_new = qlog2(qmul(qg, qconj(q0)))
    m, sh = scaling_matrix(variant, np.zeros(3), u_demo, np.zeros(3), u_new, eps)
    k = alpha_z * beta_z
    q, eta = np.array(q0, float), np.zeros(3)
    qs = []
    for i in range(num_steps):
        x = math.exp(-alpha_x * i * dt / tau)
        e = qlog2(qmul(qg, qconj(q)))
        a = (k * e - alpha_z * eta - sh * k * u_new * x + m @ forcing(w, x, c, h)) / tau
        qs.append(q.copy())
        eta = eta + dt * a
        q = qmul(qexp(dt * eta / tau), q)
    return np.array(qs)
