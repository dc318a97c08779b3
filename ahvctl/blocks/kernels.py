"""Inner-loop kernels of the blocks, in numba-compatible Python.

The kernels below the ``kernels`` marker are copied by
:mod:`ahvctl.model.generate` into the generated module, after the generated
``rhs_to``/``rhs_a``, ``lie_terms_to``/``lie_terms_a`` (the model and its
Lie derivatives on float64 arrays, into a given array or a new one),
``x_calls_to`` (sin/cos of the state, shared by both) and the layout
constants (``LIE_B``, ``CHAIN_START``, ``XBAR_INDEX``, ``THRUST_SWITCH``
...), where ``_jit`` is ``numba.njit`` (``_jit_inline``: inlined into the
caller; ``_jit_noref``: compiled without reference counting, for
functions that allocate nothing; ``_jit_lanes``, ``_jit_inline_lanes``:
those two with numpy's error model, for the batch engine's lanes).
They are copied, not imported, because numba's on-disk cache tracks only
the file a function is defined in: kernels in this file calling generated
code in another would be served stale machine code after the model
changed.  The generated file's name carries the hash of the model, so
kernels defined in it are recompiled exactly when the model changes.

This file is also an ordinary module: importing it binds the same names
from the generated module (``_jit`` as the identity), so that the kernels
can be read, linted and run as plain Python -- tests/test_performance.py
checks that the plain and the compiled kernels agree bit for bit, and both
with the plain-Python reference of the blocks
(:func:`ahvctl.blocks.plant.plant_rhs`, ``ahvctl.blocks.observer._ndo_rhs``,
:func:`ahvctl.blocks.controllers.control_law`).
"""

from math import copysign, sqrt

import numpy as np

from ..model.codegen import compiled as _compiled
from ..tools.pow_kernel import pow_exact_range, pow_k

_generated = _compiled().module
rhs_a, rhs_to = _generated.rhs_a, _generated.rhs_to
lie_terms_a, lie_terms_to = _generated.lie_terms_a, _generated.lie_terms_to
x_calls_to, N_XC = _generated.x_calls_to, _generated.N_XC
LIE_B, LIE_A, LIE_LP = _generated.LIE_B, _generated.LIE_A, _generated.LIE_LP
N_LIE = _generated.N_LIE
CHAIN_START, N_W = _generated.CHAIN_START, _generated.N_W
RELATIVE_DEGREES = _generated.RELATIVE_DEGREES
XBAR_INDEX, THRUST_SWITCH = _generated.XBAR_INDEX, _generated.THRUST_SWITCH
ENVELOPE_INDEX = _generated.ENVELOPE_INDEX
LANES, x_calls_lanes = _generated.LANES, _generated.x_calls_lanes
rhs_lanes, lie_terms_lanes = _generated.rhs_lanes, _generated.lie_terms_lanes
law_finish_unrolled = _generated.law_finish_unrolled


__all__ = ["plant_rhs_k", "ndo_rhs_k", "control_law_k", "plant_rhs_to",
           "ndo_rhs_to", "control_law_to", "elevator_rhs_to",
           "ndo_update_to", "law_finish_to", "ndo_update_lanes",
           "law_finish_lanes",
           "elevator_rate_k", "decoupled_to"]


def _jit(f):
    return f


_jit_inline = _jit_noref = _jit_lanes = _jit_inline_lanes = _jit


# --- kernels ---
# Plant, observer and controller kernels (from ahvctl/blocks/kernels.py).
#
# Each block kernel has two forms: ``*_to`` writes its result into arrays
# the caller gives (the fused loop allocates them once per run) and
# ``*_k`` returns a new array (the python-control blocks).  ``*_k`` calls
# ``*_to``: one implementation of the arithmetic for both paths.


@_jit_inline
def plant_rhs_to(x, u, d, c_low, c_high, xc, out):
    """Plant right side into out[0:7]: x (7 or more: x[0:7] is read),
    u = [delta_e, beta_c], d = [d1..d6]; xc: x_calls_to(x)."""
    c = c_low if x[5] < THRUST_SWITCH else c_high
    rhs_to(x, u, d, c, xc, out)


@_jit_noref
def _plant_rhs_call(x, u, d, c_low, c_high, xc, out):
    """plant_rhs_to (and x_calls_to) as a call: the block kernels' copy of
    the inlined arithmetic, compiled once, without reference counting."""
    x_calls_to(x, xc)
    plant_rhs_to(x, u, d, c_low, c_high, xc, out)


@_jit
def plant_rhs_k(x, u, c_low, c_high):
    """Plant right side: x (7), u = [delta_e, beta_c, d1..d6] (8)."""
    out = np.empty(7)
    _plant_rhs_call(x, u[:2], u[2:], c_low, c_high, np.empty(N_XC), out)
    return out


@_jit_inline
def ndo_rhs_to(s, so, x, ue, k0, k1, k2, c_low, c_high, xc, zero_d, F, out,
               oo):
    """NDO right side (eq. 15) into out[oo:oo + 18]: observer state
    s[so:so + 18] = [w_hat, xbar_hat, w_dot_hat], plant state x[0:7]
    (xc: x_calls_to(x)), ue = [delta_e, beta_c]; k0, k1, k2 (6) the gains
    lambda_k L_i^(1/3, 1/2, 1); zero_d six zeros, F (7) a work array."""
    c = c_low if x[5] < THRUST_SWITCH else c_high
    rhs_to(x, ue, zero_d, c, xc, F)
    ndo_update_to(s, so, x, k0, k1, k2, F, out, oo)


@_jit_inline
def ndo_update_to(s, so, x, k0, k1, k2, F, out, oo):
    """The observer's part of eq. (15) into out[oo:oo + 18], given its
    model's right side F = F(x, ue; nominal constants, d = 0)
    (ndo_rhs_to): ndo_update_lanes for one sample, with the maths
    library's pow."""
    ndo_update_lanes(s, so, x, k0, k1, k2, F, out, oo, 1, False)


@_jit_inline_lanes
def ndo_update_lanes(s, so, x, k0, k1, k2, F, out, oo, L, written_pow):
    """ndo_update_to for L samples at once (the batch engine's lanes), the
    arrays lane-minor: entry i of sample k at ``i * L + k`` (the observer
    state's entry so + i, x's entry j, F's, out's entry oo + i).  Each
    sample's operations are the one-sample ones, in their order.  ``out``
    must not overlap ``s`` or ``x``: it holds the powers
    ``abs(e0) ** (2 / 3)`` until they are used (all of them first, in a
    loop of their own, the arithmetic around them in another, which the
    compiler vectorises across the samples).  ``written_pow``: the powers
    from pow_k, the library's pow written out and inlined (the library's
    for a subnormal, inf or nan argument; 0 for 0, as the library gives),
    else from the library."""
    for i in range(6):
        j = XBAR_INDEX[i]
        for k in range(L):
            e0 = s[(so + 6 + i) * L + k] - x[j * L + k]
            out[(oo + i) * L + k] = abs(e0)
    if written_pow:
        special = False
        for m in range(oo * L, (oo + 6) * L):
            a = out[m]
            p = pow_k(a, 2 / 3)
            special |= not (a == 0.0 or pow_exact_range(a))
            out[m] = 0.0 if a == 0.0 else p     # pow(+0, 2/3) = +0
        if special:     # subnormal, inf or nan: the library's pow
            for i in range(6):
                j = XBAR_INDEX[i]
                for k in range(L):
                    a = abs(s[(so + 6 + i) * L + k] - x[j * L + k])
                    if not (a == 0.0 or pow_exact_range(a)):
                        out[(oo + i) * L + k] = a ** (2 / 3)
    else:
        for m in range(oo * L, (oo + 6) * L):
            out[m] = out[m] ** (2 / 3)
    for i in range(6):
        j = XBAR_INDEX[i]
        for k in range(L):
            z1 = s[(so + i) * L + k]
            e0 = s[(so + 6 + i) * L + k] - x[j * L + k]
            z2 = s[(so + 12 + i) * L + k]
            v0 = -k0[i] * copysign(out[(oo + i) * L + k], e0) + z1
            e1 = z1 - v0
            v1 = -k1[i] * copysign(sqrt(abs(e1)), e1) + z2
            e2 = z2 - v1
            out[(oo + i) * L + k] = v1
            out[(oo + 6 + i) * L + k] = v0 + F[j * L + k]
            sign2 = 1.0 if e2 > 0.0 else (-1.0 if e2 < 0.0 else 0.0)
            out[(oo + 12 + i) * L + k] = -k2[i] * sign2


@_jit_noref
def _ndo_rhs_call(s, x, ue, k0, k1, k2, c_low, c_high, xc, zero_d, F, out):
    """ndo_rhs_to (and x_calls_to) as a call (see _plant_rhs_call)."""
    x_calls_to(x, xc)
    ndo_rhs_to(s, 0, x, ue, k0, k1, k2, c_low, c_high, xc, zero_d, F, out, 0)


@_jit
def ndo_rhs_k(s, u, k0, k1, k2, c_low, c_high):
    """NDO right side (eq. 15): s (18) = [w_hat, xbar_hat, w_dot_hat],
    u (9) = [plant state, delta_e, beta_c]; k0, k1, k2 (6) the gains
    lambda_k L_i^(1/3, 1/2, 1)."""
    out = np.empty(18)
    _ndo_rhs_call(s, u, u[7:9], k0, k1, k2, c_low, c_high, np.empty(N_XC),
                  np.zeros(6), np.empty(7), out)
    return out


@_jit_inline
def decoupled_to(lt, r1, r2, rtol, res):
    """u = A^-1 [r1, r2] into res[0:2] (A = the decoupling matrix of the
    Lie terms lt), det A into res[3]; returns 0, or 2 for a singular A
    (``|det| <= rtol *`` the product of the rows' 2-norms, as
    ahvctl.tools.decoupling.decoupling_singular; res[0:2] not written).
    Every law that inverts A (eq. 18, the rivals) calls this one."""
    a11, a12 = lt[LIE_A], lt[LIE_A + 1]
    a21, a22 = lt[LIE_A + 2], lt[LIE_A + 3]
    det = a11 * a22 - a12 * a21
    res[3] = det
    scale = sqrt(a11 * a11 + a12 * a12) * sqrt(a21 * a21 + a22 * a22)
    if not abs(det) > rtol * scale:
        return 2
    res[0] = (a22 * r1 - a12 * r2) / det
    res[1] = (a11 * r2 - a21 * r1) / det
    return 0


@_jit_inline
def control_law_to(x, yr, w, wo, gains, weights, c_low, c_high, envelope,
                   rtol, xc, lt, res):
    """Eq. (18) for two outputs into res = [delta_e, beta_c, -, det]
    (res[0:2] the inputs when ok, the right side r_1, r_2 when the
    decoupling matrix is singular; nothing written outside the envelope);
    returns the status: 0 ok, 1 a state of ENVELOPE_INDEX outside
    ``envelope`` = [lo, hi, lo, hi, ...], 2 singular decoupling matrix
    (``|det| <= rtol *`` the product of the rows' 2-norms, as
    ahvctl.tools.decoupling.decoupling_singular).  yr[0:2] the commands, w[wo:wo + 6]
    the disturbance estimate; ``gains``: c_i0 .. c_i(rho_i - 1) of each
    output, at CHAIN_START; ``weights``: rows (k, w_1k, w_2k) of Gamma;
    xc: x_calls_to(x); lt (N_LIE) a work array."""
    for n in range(len(ENVELOPE_INDEX)):
        v = x[ENVELOPE_INDEX[n]]
        if not (envelope[2 * n] <= v <= envelope[2 * n + 1]):
            return 1
    c = c_low if x[5] < THRUST_SWITCH else c_high
    lie_terms_to(x, c, xc, lt)
    return law_finish_to(lt, yr, w, wo, gains, weights, rtol, res)


@_jit_inline
def law_finish_to(lt, yr, w, wo, gains, weights, rtol, res):
    """Eq. (18) from the Lie terms lt at the state (control_law_to, after
    the envelope check): law_finish_lanes for one sample.  Returns 0, or
    2 for a singular decoupling matrix."""
    if law_finish_lanes(lt, yr, w, wo, 1, 0, gains, weights, rtol, res, 1):
        return 2
    return 0


@_jit_inline_lanes
def law_finish_lanes(lt, yr, w, wo, ws, wl, gains, weights, rtol, res, L):
    """Eq. (18) from the Lie terms for L samples at once (the batch
    engine's lanes): lt (N_LIE entries) and res (4) lane-minor, entry i of
    sample k at ``i * L + k``; yr the commands (the same for all); the
    disturbance estimate of sample k, entry i, at ``w[(wo + i) * ws + k *
    wl]``.  res as control_law_to's, but a sample whose decoupling matrix
    is singular keeps r_1, r_2 (the right side it would invert) in
    res[0:2].  Returns the singular samples as bits (bit k: sample k).
    Each sample's operations are the one-sample ones, in their order."""
    for i in range(2):      # r_i = -B_i - sum_k c_ik (z_k - yr_i [k = 0])
        z = CHAIN_START[i]
        for k in range(L):
            res[i * L + k] = (-lt[(LIE_B + i) * L + k]
                              - gains[z] * (lt[z * L + k] - yr[i]))
        for n in range(1, RELATIVE_DEGREES[i]):
            for k in range(L):
                res[i * L + k] -= gains[z + n] * lt[(z + n) * L + k]
    for n in range(weights.shape[0]):
        b = LIE_LP + N_W * int(weights[n, 0])
        for k in range(L):
            q = wo * ws + k * wl
            lpw = (lt[b * L + k] * w[q] + lt[(b + 1) * L + k] * w[q + ws]
                   + lt[(b + 2) * L + k] * w[q + 2 * ws]
                   + lt[(b + 3) * L + k] * w[q + 3 * ws]
                   + lt[(b + 4) * L + k] * w[q + 4 * ws]
                   + lt[(b + 5) * L + k] * w[q + 5 * ws])
            res[k] -= weights[n, 1] * lpw
            res[L + k] -= weights[n, 2] * lpw
    singular = 0
    for k in range(L):      # u = A^-1 [r1, r2] (decoupled_to)
        a11, a12 = lt[LIE_A * L + k], lt[(LIE_A + 1) * L + k]
        a21, a22 = lt[(LIE_A + 2) * L + k], lt[(LIE_A + 3) * L + k]
        r1, r2 = res[k], res[L + k]
        det = a11 * a22 - a12 * a21
        res[3 * L + k] = det
        scale = sqrt(a11 * a11 + a12 * a12) * sqrt(a21 * a21 + a22 * a22)
        if not abs(det) > rtol * scale:
            singular |= 1 << k
        else:
            res[k] = (a22 * r1 - a12 * r2) / det
            res[L + k] = (a11 * r2 - a21 * r1) / det
    return singular


@_jit_noref
def _control_law_call(x, yr, w, gains, weights, c_low, c_high, envelope,
                      rtol, xc, lt, res):
    """control_law_to (and x_calls_to) as a call (see _plant_rhs_call)."""
    x_calls_to(x, xc)
    return control_law_to(x, yr, w, 0, gains, weights, c_low, c_high,
                          envelope, rtol, xc, lt, res)


@_jit
def control_law_k(x, yr, w_hat, gains, weights, c_low, c_high, envelope, rtol):
    """Eq. (18) (see control_law_to).  Returns [delta_e, beta_c, status,
    det] (zeros where control_law_to writes nothing)."""
    out = np.zeros(4)
    out[2] = _control_law_call(x, yr, w_hat, gains, weights, c_low, c_high,
                               envelope, rtol, np.empty(N_XC),
                               np.empty(N_LIE), out)
    if out[2] != 0.0:
        out[0] = out[1] = 0.0
    return out


@_jit_inline
def elevator_rhs_to(x, xo, cmd, act, out, oo):
    """Elevator actuator (ahvctl.blocks.actuators) into out[oo:oo + 2]:
    x[xo:xo + 2] = [delta_e, r], act = [wn, zeta, P, R].  The same
    operations as actuators._elevator_rhs."""
    delta, r = x[xo], x[xo + 1]
    P, R = act[2], act[3]
    wn, zeta = act[0], act[1]
    c = min(max(cmd, -P), P)
    r_dot = wn * wn * (c - delta) - 2.0 * zeta * wn * r
    if (r >= R and r_dot > 0.0) or (r <= -R and r_dot < 0.0):
        r_dot = 0.0
    out[oo] = elevator_rate_k(delta, r, P, R)
    out[oo + 1] = r_dot


@_jit_inline
def elevator_rate_k(delta, r, P, R):
    """The surface's rate: clip(r, +-R), 0 against a stop."""
    rate = min(max(r, -R), R)
    if (delta >= P and rate > 0.0) or (delta <= -P and rate < 0.0):
        return 0.0
    return rate
