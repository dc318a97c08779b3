"""Inner-loop kernels of the blocks, in numba-compatible Python.

This file is not imported as a module: :mod:`ahvctl.codegen` appends the
part below the ``kernels`` marker to the generated module, where
``rhs_a``, ``lie_terms_a`` (the model and its Lie derivatives on float64
arrays), ``_jit`` (``numba.njit`` or the identity), ``np`` and the math
functions are defined.  The kernels perform, operation for operation, the
arithmetic of the plain-Python reference implementation
(:func:`ahvctl.plant.plant_rhs`, ``ahvctl.observer._ndo_rhs``,
:func:`ahvctl.controllers.control_law`); ``tests/test_performance.py``
checks that both give the same trajectories.
"""
# ruff: noqa: F821  (names defined by the generated module)

# --- kernels ---
# Plant, observer and controller kernels (from ahvctl/_kernels.py).

#: Thrust branch switch (beta), as ahvctl.constants.THRUST_SWITCH_BETA.
THRUST_SWITCH = 1.0


@_jit
def plant_rhs_k(x, u, c_low, c_high):
    """Plant right side: x (7), u = [delta_e, beta_c, d1..d6] (8)."""
    if x[5] < THRUST_SWITCH:
        return rhs_a(x, u[:2], u[2:], c_low)
    return rhs_a(x, u[:2], u[2:], c_high)


@_jit
def ndo_rhs_k(s, u, k0, k1, k2, c_low, c_high):
    """NDO right side (eq. 15): s (18) = [w_hat, xbar_hat, w_dot_hat],
    u (9) = [plant state, delta_e, beta_c]; k0, k1, k2 (6) the gains
    lambda_k L_i^(1/3, 1/2, 1)."""
    x = u[:7]
    if x[5] < THRUST_SWITCH:
        F = rhs_a(x, u[7:9], np.zeros(6), c_low)
    else:
        F = rhs_a(x, u[7:9], np.zeros(6), c_high)
    out = np.empty(18)
    for i in range(6):
        j = i if i < 5 else 6          # xbar: every state but beta
        z1 = s[i]
        e0 = s[6 + i] - x[j]
        z2 = s[12 + i]
        v0 = -k0[i] * copysign(abs(e0) ** (2 / 3), e0) + z1
        e1 = z1 - v0
        v1 = -k1[i] * copysign(sqrt(abs(e1)), e1) + z2
        e2 = z2 - v1
        out[i] = v1
        out[6 + i] = v0 + F[j]
        out[12 + i] = -k2[i] * ((e2 > 0.0) - (e2 < 0.0))
    return out


@_jit
def control_law_k(x, yr, w_hat, g, weights, c_low, c_high, envelope, rtol):
    """Eq. (18).  Returns [delta_e, beta_c, status, det]: status 0 ok,
    1 state outside ``envelope`` = [V_lo, V_hi, h_lo, h_hi, a_lo, a_hi],
    2 singular decoupling matrix (|det| <= rtol * row-norm product)."""
    out = np.zeros(4)
    if not (envelope[0] <= x[0] <= envelope[1]
            and envelope[2] <= x[2] <= envelope[3]
            and envelope[4] <= x[3] <= envelope[5]):
        out[2] = 1.0
        return out
    if x[5] < THRUST_SWITCH:
        T = lie_terms_a(x, c_low)
    else:
        T = lie_terms_a(x, c_high)
    r1 = -T[7] - g[0] * (T[0] - yr[0]) - g[1] * T[1] - g[2] * T[2]
    r2 = (-T[8] - g[3] * (T[3] - yr[1]) - g[4] * T[4] - g[5] * T[5]
          - g[6] * T[6])
    for n in range(weights.shape[0]):
        b = 13 + 6 * int(weights[n, 0])
        lpw = (T[b] * w_hat[0] + T[b + 1] * w_hat[1] + T[b + 2] * w_hat[2]
               + T[b + 3] * w_hat[3] + T[b + 4] * w_hat[4]
               + T[b + 5] * w_hat[5])
        r1 -= weights[n, 1] * lpw
        r2 -= weights[n, 2] * lpw
    a11, a12, a21, a22 = T[9], T[10], T[11], T[12]
    det = a11 * a22 - a12 * a21
    out[3] = det
    scale = (abs(a11) + abs(a12)) * (abs(a21) + abs(a22))
    if not abs(det) > rtol * scale:
        out[2] = 2.0
        return out
    out[0] = (a22 * r1 - a12 * r2) / det
    out[1] = (a11 * r2 - a21 * r1) / det
    return out
