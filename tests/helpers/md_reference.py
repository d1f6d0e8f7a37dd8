"""Slow, obvious references for the MD tests: O(N²) pair forces and the exact two-body ODE."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp


def naive_forces(x, v, w, A=10.0, beta=1.0, mu=0.5, clip=False):
    """All-pairs forces (N, 2), torques (N,) and contact count, straight from the paper."""
    n = len(x)
    f = np.zeros((n, 2))
    tq = np.zeros(n)
    contacts = 0
    for i in range(n):
        d = x[i] - x
        r = np.hypot(d[:, 0], d[:, 1])
        for j in np.flatnonzero((r < 2.0) & (np.arange(n) != i)):
            nvec = d[j] / r[j]
            tvec = np.array([-nvec[1], nvec[0]])
            xi = 2.0 - r[j]
            xidot = -np.dot(v[i] - v[j], nvec)
            fe = 0.5 * (xi / 2) ** 1.5
            fv = A * xidot * 3.0 / 8.0 * (xi / 2) ** 0.5
            fn = fe + fv
            if clip:
                fn = max(fn, 0.0)
            # velocities of the two disks' material at the contact point (midway)
            arm = r[j] / 2
            ui = v[i] + w[i] * np.array([arm * nvec[1], -arm * nvec[0]])  # ω × (−arm n)
            uj = v[j] + w[j] * np.array([-arm * nvec[1], arm * nvec[0]])  # ω × (+arm n)
            vt = np.dot(ui - uj, tvec)
            ff = -np.sign(vt) * min(beta * abs(vt), mu * abs(fn))
            f[i] += fn * nvec + ff * tvec
            lever = -arm * nvec
            tq[i] += lever[0] * ff * tvec[1] - lever[1] * ff * tvec[0]
            contacts += 1
    return f, tq, contacts // 2


def exact_restitution(g, A=10.0, clip=False):
    """Normal restitution of a head-on two-disk contact: ξ'' = −2 F_n(ξ, ξ'), ξ(0)=0, ξ'(0)=g.

    Integrated with DOP853 at rtol 1e-12 until the overlap returns to zero.
    """

    def rhs(t, y):
        xi, xd = y
        h = max(xi, 0.0) / 2
        fn = 0.5 * h**1.5 + A * xd * 0.375 * h**0.5
        if clip:
            fn = max(fn, 0.0)
        return [xd, -2.0 * fn]

    def sep(t, y):
        return y[0]

    sep.terminal = True
    sep.direction = -1
    sol = solve_ivp(rhs, [0, 1e6], [1e-300, g], events=sep, rtol=1e-12, atol=1e-18,
                    method="DOP853")  # fmt: skip
    return -sol.y_events[0][0][1] / g
