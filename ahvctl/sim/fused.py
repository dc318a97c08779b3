"""The batch engine's fused loop, in numba-compatible Python.

Plant, NDO, control law and actuators of the Fig. 1 loop (the block
kernels of :mod:`ahvctl.blocks.kernels`) integrated with RK4 in one
compiled function (``run_loop_k``) that reproduces, operation for
operation, ``ct.input_output_response`` with
:class:`ahvctl.tools.solvers.RK4` over the scheduled interconnect.
:mod:`ahvctl.sim.batch` drives it.

As for the block kernels, the code below the ``kernels`` marker is copied
into the generated module (after the block kernels) and compiled there;
importing this file binds the plain-Python forms, so that the loop can be
read, linted and run without numba.
"""

from math import sqrt  # noqa: F401 - as the generated module's header

import numpy as np

from ..blocks.discrete import implicit_ndo_step  # noqa: F401 - as generated
from ..blocks.faults import fault_value_k  # noqa: F401 - as generated
from ..blocks.rival_kernels import (  # noqa: F401 - as generated
    rival_law_to,
    rival_rhs_to,
)
from ..blocks.kernels import (  # noqa: F401 - the generated module's names
    N_LIE,
    N_XC,
    THRUST_SWITCH,
    XBAR_INDEX,
    control_law_to,
    elevator_rate_k,
    elevator_rhs_to,
    ndo_rhs_to,
    plant_rhs_to,
    rhs_to,
    x_calls_to,
)

__all__ = ["run_loop_k", "loop_signals_to", "loop_rhs_to", "lag_output_to",
           "lag_rhs_to", "CFG_NDO", "CFG_ACT", "CFG_NOISE", "CFG_NDO_CMD",
           "CFG_LAG", "CFG_NDO_AT", "CFG_ELEVATOR_AT", "CFG_LAG_AT",
           "CFG_FAULTS", "CFG_SENSOR_FAULTS", "CFG_HELD", "CFG_RIVAL",
           "CFG_RIVAL_AT", "N_CFG", "SCFG_RIVAL", "SCFG_RIVAL_AT",
           "SCFG_RIVAL_N", "CFG_MODEL", "CFG_MODEL_AT", "CFG_ENGINE",
           "CFG_ENGINE_AT", "CFG_LEAD", "ACT_LEAD", "ACT_ENGINE",
           "engine_model_rhs_to",
           "copy_k", "dense_rows_k", "dense_rows_at_k", "switch_value_k",
           "rk4_advance_k", "split_k",
           "start_outputs_k", "stage_sums_k", "row_outputs_k",
           "run_sampled_k", "SCFG_METHOD", "SCFG_DELAY", "SCFG_NDO_ACTUAL",
           "SCFG_DELAY_AT", "N_SCFG", "M_NONE", "M_EXPLICIT", "M_IMPLICIT",
           "M_CONTINUOUS",
           "ST_OK", "ST_ENVELOPE", "ST_SINGULAR", "ST_DIVERGED"]


def _jit(f):            # in the generated module: numba.njit and its forms
    return f


_jit_inline = _jit_noref = _jit


# --- kernels ---
# The fused loop of the batch engine (from ahvctl/sim/fused.py).
# Status codes of loop_rhs_to / run_loop_k.
ST_OK, ST_ENVELOPE, ST_SINGULAR, ST_DIVERGED = 0, 1, 2, 3


@_jit_inline
def _search_k(T_in, t, i):
    """np.searchsorted(T_in, t) (side 'left': the first index with
    T_in[index] >= t) of a sorted T_in, walking from the guess i (the
    previous evaluation's index: a step or two away)."""
    n = T_in.shape[0]
    if i > n:
        i = n
    while i > 0 and T_in[i - 1] >= t:
        i -= 1
    while i < n and T_in[i] < t:
        i += 1
    return i


@_jit_inline
def input_to(T_in, U, t, out, hint):
    """python-control's ufun (linear interpolation of the input samples)
    into out; hint[0]: the last searchsorted index (updated)."""
    n = T_in.shape[0]
    idx = _search_k(T_in, t, hint[0])
    hint[0] = idx
    if idx < 1:
        idx = 1
    elif idx > n - 1:
        idx = n - 1
    f = (t - T_in[idx - 1]) / (T_in[idx] - T_in[idx - 1])
    for j in range(U.shape[0]):
        out[j] = U[j, idx - 1] * (1. - f) + U[j, idx] * f


@_jit_inline
def measured_to(x, bias, table, ts, t, out):
    """The sensor block's output (x + bias) + noise(t) into out, with
    ahvctl.blocks.actuators.BandLimitedNoise at t from its sample table."""
    s = max(t, 0.0) / ts
    k = int(np.floor(s))
    frac = s - k
    if frac == 0.0:
        for j in range(7):
            out[j] = (x[j] + bias[j]) + table[k, j]
    else:
        for j in range(7):
            a = table[k, j]
            out[j] = (x[j] + bias[j]) + (a + frac * (table[k + 1, j] - a))


#: Entries of the fused loop's ``cfg`` (int64): which blocks the loop has
#: and the offsets of their states, from the named state layout
#: (:func:`ahvctl.sim.loop.state_layout`, read by ahvctl.sim.batch).
#: CFG_RIVAL: the controller's law (0: eq. 18; else a rival's kind code,
#: ahvctl.blocks.rival_kernels, its parameters in ``gains``, its states
#: at CFG_RIVAL_AT).
CFG_NDO, CFG_ACT, CFG_NOISE, CFG_NDO_CMD, CFG_LAG = 0, 1, 2, 3, 4
CFG_NDO_AT, CFG_ELEVATOR_AT, CFG_LAG_AT = 5, 6, 7
CFG_FAULTS, CFG_SENSOR_FAULTS, CFG_HELD = 8, 9, 10
CFG_RIVAL, CFG_RIVAL_AT = 11, 12
#: the controller's actuator model (ahvctl.blocks.actuator_model: the NDO
#: reads its output) and the offset of its elevator states
CFG_MODEL, CFG_MODEL_AT = 13, 14
#: partial inversion (ahvctl.blocks.engine_model): the law reads the engine
#: model (its states at CFG_ENGINE_AT); the elevator lead
CFG_ENGINE, CFG_ENGINE_AT, CFG_LEAD = 15, 16, 17
N_CFG = 18
#: Entries of ``act`` beyond the actuators' six: the elevator lead's K,
#: the engine model's zeta and wn.
ACT_LEAD, ACT_ENGINE = 6, 7


@_jit_inline
def stage_disturbance_to(D, t, j, out):
    """The sampled-data simulator's disturbance in step j at t into
    out[2:8] (ahvctl.sim.sampled): piecewise linear through its samples at
    the step's start, middle and end, D rows 3j .. 3j + 2 = [d1..d6, T_j,
    dt]."""
    r = 3 * j
    theta = (t - D[r, 6]) / D[r, 7]
    if theta <= 0.5:
        s = 2.0 * theta
        for i in range(6):
            a = D[r, i]
            out[2 + i] = a + s * (D[r + 1, i] - a)
    else:
        s = 2.0 * theta - 1.0
        for i in range(6):
            a = D[r + 1, i]
            out[2 + i] = a + s * (D[r + 2, i] - a)


@_jit_inline
def lag_output_to(y, lo, raw, tau, out):
    """The sensor lag's output (ahvctl.blocks.sensor_lag) into out: the lag
    state y[lo + k] of each lagged state j (tau[j] > 0, in order), the
    input raw[j] of the others."""
    k = lo
    for j in range(7):
        if tau[j] > 0.0:
            out[j] = y[k]
            k += 1
        else:
            out[j] = raw[j]


@_jit_inline
def lag_rhs_to(y, lo, raw, tau, dy):
    """The sensor lag's right side into dy[lo:]: (raw_j - s) / tau_j."""
    k = lo
    for j in range(7):
        if tau[j] > 0.0:
            dy[k] = (raw[j] - y[k]) / tau[j]
            k += 1


@_jit_inline
def engine_model_rhs_to(y, g, bc, w6, zeta, wn, dy):
    """The engine model (ahvctl.blocks.engine_model) into dy[g:g + 2]:
    y[g:g + 2] = [beta_m, beta_dot_m], driven by bc and w_hat6.  The same
    operations as the block's right side."""
    dy[g] = y[g + 1]
    dy[g + 1] = (-2.0 * zeta * wn * y[g + 1] - wn * wn * y[g]
                 + wn * wn * bc + w6)


@_jit_noref
def _law_k(x, yr, w, wo, gains, weights, c_lo, c_hi, envelope, rtol, xc, lt,
           res):
    """control_law_to as a call: one compiled copy of the law and its Lie
    terms for every evaluation of the fused loops (the RK4 stages, the
    output rows, the samples of the sampled loop)."""
    return control_law_to(x, yr, w, wo, gains, weights, c_lo, c_hi,
                          envelope, rtol, xc, lt, res)


@_jit_noref
def _rival_law_call(kind, x, yr, s, so, p, c_lo, c_hi, envelope, rtol, xc,
                    lt, res):
    """rival_law_to as a call (as _law_k for eq. 18)."""
    return rival_law_to(kind, x, yr, s, so, p, c_lo, c_hi, envelope, rtol,
                        xc, lt, res)


@_jit_inline
def loop_signals_to(t, y, T_in, U, cfg, c_lo, c_hi, gains, weights, envelope,
                    rtol, act, noise, noise_ts, bias, wk):
    """The Fig. 1 loop's internal signals at (t, y), as the scheduled
    interconnect forms them, into the work arrays ``wk`` = (u_ext (8),
    sensor output (7), lie terms (N_LIE), law result (4), plant input
    [delta_e, beta_c] (2), F (7), six zeros, searchsorted hint (1, int),
    x_calls_to of the plant state and of the measured one (N_XC each;
    the first serves both when the true state is read), the sensor lag's
    output (7), its time constants (7; 0: not lagged), the reading after
    the sensor faults (7), the plant's input after the surface and engine
    faults (2), the fault table (ahvctl.blocks.faults.fault_table, hold
    columns indexing y), the actuator model's output (2), the state the
    law reads with the engine model's beta, beta_dot (7) and its
    x_calls_to (N_XC)).  ``cfg``: see the CFG_* entries.  Returns the
    control law's status."""
    (u_ext, xm, lt, res, u_pl, _, zero6, hint, xc_y, xc_m, xl, tau, xf,
     u_eff, ftab, u_mod, x_law, xc_law) = wk
    if cfg[CFG_HELD]:       # sampled loop: the disturbance of step hint[0]
        stage_disturbance_to(U, t, hint[0], u_ext)
    else:
        input_to(T_in, U, t, u_ext, hint)
    if cfg[CFG_NOISE]:
        measured_to(y, bias, noise, noise_ts, t, xm)
        x = xm
        xc = xc_m
    else:
        x = y
        xc = xc_y
    if cfg[CFG_LAG]:
        lag_output_to(y, cfg[CFG_LAG_AT], x, tau, xl)
        x = xl
        xc = xc_m
    if cfg[CFG_SENSOR_FAULTS]:
        nf = ftab.shape[0]
        for j in range(7):
            xf[j] = fault_value_k(t, x[j], 2.0 + j, ftab, y, nf)
        x = xf
        xc = xc_m
    x_calls_to(x, xc)
    if cfg[CFG_ENGINE]:     # partial inversion: beta from the engine model
        g = cfg[CFG_ENGINE_AT]
        for j in range(5):
            x_law[j] = x[j]
        x_law[5] = y[g]
        x_law[6] = y[g + 1]
        x_calls_to(x_law, xc_law)
    if cfg[CFG_HELD]:       # res holds the held commands: no law here
        st = 0
    elif cfg[CFG_RIVAL]:    # a rival's law, its states in y
        st = _rival_law_call(cfg[CFG_RIVAL], x, u_ext, y, cfg[CFG_RIVAL_AT],
                             gains, c_lo, c_hi, envelope, rtol, xc, lt, res)
    else:
        if cfg[CFG_NDO]:
            w, wo = y, cfg[CFG_NDO_AT]
        else:
            w, wo = zero6, 0
        if cfg[CFG_ENGINE]:
            st = _law_k(x_law, u_ext, w, wo, gains, weights, c_lo, c_hi,
                        envelope, rtol, xc_law, lt, res)
        else:
            st = _law_k(x, u_ext, w, wo, gains, weights, c_lo, c_hi,
                        envelope, rtol, xc, lt, res)
    if cfg[CFG_ACT]:
        e = cfg[CFG_ELEVATOR_AT]
        u_pl[0] = min(max(y[e], -act[2]), act[2])
        u_pl[1] = min(max(res[1], act[4]), act[5])
    else:
        u_pl[0] = res[0]
        u_pl[1] = res[1]
    if cfg[CFG_MODEL]:      # the actuator model: the commands, as limited
        m = cfg[CFG_MODEL_AT]
        u_mod[0] = min(max(y[m], -act[2]), act[2])
        u_mod[1] = min(max(res[1], act[4]), act[5])
    if cfg[CFG_LEAD]:       # the elevator lead (u_mod[0]: the model's state)
        k = act[ACT_LEAD]
        res[0] = k * res[0] - (k - 1.0) * u_mod[0]
    if cfg[CFG_FAULTS]:
        nf = ftab.shape[0]
        u_eff[0] = fault_value_k(t, u_pl[0], 0.0, ftab, y, nf)
        u_eff[1] = fault_value_k(t, u_pl[1], 1.0, ftab, y, nf)
    else:
        u_eff[0] = u_pl[0]
        u_eff[1] = u_pl[1]
    return st


@_jit_noref
def loop_signals_call(t, y, T_in, U, cfg, c_lo, c_hi, gains, weights,
                      envelope, rtol, act, noise, noise_ts, bias, wk):
    """loop_signals_to as a call: the evaluations outside the RK4 stages
    (at t0 and the output rows), so that the inlined control law and Lie
    terms are compiled twice, not three times."""
    return loop_signals_to(t, y, T_in, U, cfg, c_lo, c_hi, gains, weights,
                           envelope, rtol, act, noise, noise_ts, bias, wk)


@_jit_inline
def loop_rhs_to(t, y, T_in, U, cfg, c_plant_lo, c_plant_hi, c_lo, c_hi,
                k0, k1, k2, gains, weights, envelope, rtol, act, noise,
                noise_ts, bias, wk, dist, dy):
    """Right side of the fused loop (plant, NDO, elevator) into dy; returns
    the status.  ``dist`` is wk[0][2:] (the disturbances)."""
    status = loop_signals_to(t, y, T_in, U, cfg, c_lo, c_hi, gains, weights,
                             envelope, rtol, act, noise, noise_ts, bias, wk)
    if status != 0:
        return status
    (_, xm, _, res, u_pl, F, zero6, _, xc_y, xc_m, xl, tau, xf, u_eff,
     ftab, u_mod, _, _) = wk
    if cfg[CFG_NOISE] or cfg[CFG_LAG] or cfg[CFG_SENSOR_FAULTS]:
        x_calls_to(y, xc_y)
        x, xc = xm, xc_m            # what the sensors give both
        if cfg[CFG_LAG]:
            x = xl
        if cfg[CFG_SENSOR_FAULTS]:
            x = xf
    else:
        x, xc = y, xc_y
    plant_rhs_to(y, u_eff, dist, c_plant_lo, c_plant_hi, xc_y, dy)
    if cfg[CFG_NDO]:
        if cfg[CFG_NDO_CMD]:
            ue = res
        elif cfg[CFG_MODEL]:
            ue = u_mod
        else:
            ue = u_pl
        o = cfg[CFG_NDO_AT]
        ndo_rhs_to(y, o, x, ue, k0, k1, k2, c_lo, c_hi, xc, zero6, F, dy, o)
    if cfg[CFG_ACT]:
        e = cfg[CFG_ELEVATOR_AT]
        elevator_rhs_to(y, e, res[0], act, dy, e)
    if cfg[CFG_MODEL]:
        m = cfg[CFG_MODEL_AT]
        elevator_rhs_to(y, m, res[0], act, dy, m)
    if cfg[CFG_ENGINE]:     # the limited command (the model's) and w_hat6
        engine_model_rhs_to(y, cfg[CFG_ENGINE_AT],
                            u_mod[1] if cfg[CFG_MODEL] else res[1],
                            y[cfg[CFG_NDO_AT] + 5], act[ACT_ENGINE],
                            act[ACT_ENGINE + 1], dy)
    if cfg[CFG_LAG]:
        lag_rhs_to(y, cfg[CFG_LAG_AT], xm if cfg[CFG_NOISE] else y, tau, dy)
    if cfg[CFG_RIVAL]:      # the rival's states (after its law, above)
        a = cfg[CFG_RIVAL_AT]
        rival_rhs_to(cfg[CFG_RIVAL], x, wk[0], y, a, gains, wk[2], res, dy,
                     a)
    if cfg[CFG_FAULTS]:
        for i in range(ftab.shape[0]):      # holds keep their value
            if ftab[i, 5] >= 0.0:
                dy[int(ftab[i, 5])] = 0.0
    return 0


@_jit_inline
def _dense_point_k(x, H1, H2, K3, K4, y_old, y_new, j):
    """Component j of ahvctl.tools.solvers.RK4DenseOutput._point at theta = x."""
    if abs(x - 1.0) <= 1e-12:
        return y_new[j]
    if abs(x) <= 1e-12:
        return y_old[j]
    x2 = x * x
    x3 = x2 * x * (2.0 / 3.0)
    b2 = x2 - x3
    v = H1[j] * (2.0 * (x - 1.5 * x2 + x3))
    v += H2[j] * (2.0 * b2)
    v += K3[j] * b2
    v += K4[j] * (x3 - 0.5 * x2)
    v += y_old[j]
    return v


@_jit_inline
def switch_value_k(n, t, y, jumps, beta_index, k=0, L=1):
    """Switching function n: beta - THRUST_SWITCH (n = 0 when beta_index >=
    0), then t - t_jump for each jump; y's component j at ``j * L + k``
    (lane k of the lanes' arrays; one sample: y itself)."""
    if beta_index >= 0:
        if n == 0:
            return y[beta_index * L + k] - THRUST_SWITCH
        return t - jumps[n - 1]
    return t - jumps[n]


@_jit_noref
def _theta_at_k(level, sign, n, t, h, H1, H2, K3, K4, y_old, y_new, jumps,
                beta_index):
    """ahvctl.tools.solvers.RK4 theta_at: bisection for g = level on the step's
    interpolant.  Returns (lo, hi)."""
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        tm = t + mid * h
        if beta_index >= 0 and n == 0:
            g = _dense_point_k((tm - t) / h, H1, H2, K3, K4, y_old, y_new,
                               beta_index) - THRUST_SWITCH
        else:
            g = switch_value_k(n, tm, y_old, jumps, beta_index)
        if sign * (g - level) > 0:
            lo = mid
        else:
            hi = mid
    return lo, hi


@_jit_inline
def split_k(t, t_new, h, k, dt, rk, last_split, jumps, beta_index, margin):
    """RK4._switch_points of the step attempted from (t, rk[0]) to (t_new,
    rk[6]): the first switch it crosses (-1: none; a switch split in the
    last 10 grid steps is not looked at) and the ends (pa, pb) of the
    bracket around its crossing, with whether each lies inside the step
    (a_in, b_in).  Returns (n, pa, pb, a_in, b_in)."""
    y, H1, H2, K3, K4, y_new = rk[0], rk[1], rk[2], rk[3], rk[4], rk[6]
    n_sw = (1 if beta_index >= 0 else 0) + jumps.shape[0]
    chatter = 10
    best_n = -1
    best_ta = 0.0
    best_tb = 0.0
    for n in range(n_sw):
        if 0 < k - last_split[n] < chatter:
            continue
        g0 = switch_value_k(n, t, y, jumps, beta_index)
        g1 = switch_value_k(n, t_new, y_new, jumps, beta_index)
        if not (g0 * g1 < 0.0) or abs(g0) <= margin:
            continue
        sign = 1.0 if g0 > 0 else -1.0
        ta = _theta_at_k(sign * margin, sign, n, t, h, H1, H2, K3,
                         K4, y, y_new, jumps, beta_index)[0]
        tb = _theta_at_k(-sign * margin, sign, n, t, h, H1, H2, K3,
                         K4, y, y_new, jumps, beta_index)[1]
        if best_n < 0 or ta < best_ta:
            best_n, best_ta, best_tb = n, ta, tb
    if best_n < 0:
        return best_n, 0.0, 0.0, False, False
    tiny = 1e-9 * dt + 8 * _spacing_k(abs(t) + abs(t_new))
    pa = t + best_ta * h
    pb = t + best_tb * h
    a_in = (pa - t) > tiny and (t_new - pa) > tiny
    b_in = (pb - t) > tiny and (t_new - pb) > tiny
    return best_n, pa, pb, a_in, b_in


@_jit_noref
def _spacing_k(x):
    """np.spacing of a non-negative float."""
    return np.nextafter(x, np.inf) - x


@_jit_inline
def copy_k(dst, src):
    """dst[:] = src (a slice assignment would allocate)."""
    for j in range(dst.shape[0]):
        dst[j] = src[j]


@_jit_inline
def store_outputs_k(Uo, i, u_pl, res, u_eff):
    """Row i of the outputs: delta_e, beta_c, delta_e_cmd, beta_c_cmd,
    delta_e_eff, beta_c_eff."""
    Uo[i, 0] = u_pl[0]
    Uo[i, 1] = u_pl[1]
    Uo[i, 2] = res[0]
    Uo[i, 3] = res[1]
    Uo[i, 4] = u_eff[0]
    Uo[i, 5] = u_eff[1]


@_jit_inline
def stage_sums_k(stage, h, h2, n, y, f, H1, H2, K3, K4, ys, y_new):
    """RK4._attempt's sums after stage ``stage`` (0-3) of slope f, entries
    0 .. n - 1, element by element (the same operations as its numpy
    expressions, without temporaries): the next stage's state ys, or, after
    the last, y_new.  The lanes call it on their lane-minor arrays."""
    if stage == 0:
        for j in range(n):
            H1[j] = h2 * f[j]
            ys[j] = y[j] + H1[j]
    elif stage == 1:
        for j in range(n):
            H2[j] = h2 * f[j]
            ys[j] = y[j] + H2[j]
    elif stage == 2:
        for j in range(n):
            K3[j] = h * f[j]
            ys[j] = y[j] + K3[j]
    else:
        third = 1.0 / 3.0
        for j in range(n):
            K4[j] = h * f[j]
            y_new[j] = ((((H2[j] * 2.0 + H1[j]) + K3[j])
                         + K4[j] * 0.5) * third) + y[j]


@_jit_inline
def start_outputs_k(t, t_out, Uo, have_out, ist, u_pl, res, u_eff):
    """The outputs of the rows whose state is the step's start (t, y), from
    its first stage: the row snapped to the end of the last step (ist[3],
    then -1) and a row at t (ist[4], the next row)."""
    snapped = ist[3]
    if snapped >= 0 and t_out[snapped] == t:
        store_outputs_k(Uo, snapped, u_pl, res, u_eff)
        have_out[snapped] = True
    ist[3] = -1
    row = ist[4]
    if row < t_out.shape[0] and t_out[row] == t:
        # a row at the step's start (its state: y, as the dense output
        # gives it at theta = 0)
        store_outputs_k(Uo, row, u_pl, res, u_eff)
        have_out[row] = True


@_jit_inline
def dense_rows_k(t, t_new, row, t_out, Y, rk, progress, snapped):
    """solve_ivp's t_eval for the step from t to t_new: the rows from
    ``row`` with t_out <= t_new filled from the step's dense output (which
    snaps to its ends).  Returns (the next row, the row snapped to t_new
    or ``snapped``)."""
    return dense_rows_at_k(t, t_new, row, t_out, Y, rk[0], rk[1], rk[2],
                           rk[3], rk[4], rk[6], 0, 1, progress, snapped)


@_jit_inline
def dense_rows_at_k(t, t_new, row, t_out, Y, y, H1, H2, K3, K4, y_new, k,
                    L, progress, snapped):
    """dense_rows_k on the step's state and stages held lane-minor (the
    lanes: component j of lane k at ``j * L + k``; one sample: k = 0,
    L = 1)."""
    nx = Y.shape[1]
    h = t_new - t
    while row < t_out.shape[0] and t_out[row] <= t_new:
        x = (t_out[row] - t) / h
        if abs(x - 1.0) <= 1e-12:           # the dense output's snap
            for j in range(nx):
                Y[row, j] = y_new[j * L + k]
            snapped = row
        else:
            for j in range(nx):
                Y[row, j] = _dense_point_k(x, H1, H2, K3, K4, y, y_new,
                                           j * L + k)
        row += 1
        progress[0] = row
    return row, snapped


@_jit_noref
def _reset_k(t, y, stop, stops, T_in, U, cfg, c_lo, c_hi, gains, weights,
             envelope, rtol, act, noise, noise_ts, bias, wk):
    """Reset ``stop`` (a row of ``stops``: time, fault row) at (t, y): the
    fault's hold state becomes its signal's value at t before the fault
    (ahvctl.blocks.faults, the block's reset).  Returns the control law's
    status at (t, y)."""
    st = loop_signals_call(t, y, T_in, U, cfg, c_lo, c_hi, gains, weights,
                           envelope, rtol, act, noise, noise_ts, bias, wk)
    if st != 0:
        return st
    xm, u_pl, xl, ftab = wk[1], wk[4], wk[10], wk[14]
    i = int(stops[stop, 1])
    target = ftab[i, 0]
    if target < 2.0:
        v = u_pl[int(target)]
    else:
        j = int(target) - 2
        if cfg[CFG_LAG]:
            v = xl[j]
        elif cfg[CFG_NOISE]:
            v = xm[j]
        else:
            v = y[j]
    y[int(ftab[i, 5])] = fault_value_k(t, v, target, ftab, y, i)
    return 0


@_jit_inline
def _work_arrays(n_u, y0, lag, faults):
    """The work arrays of both drivers: ``wk`` (see loop_signals_to; its
    first, the n_u external inputs, also returned), the RK4 stages ``rk``
    (rows y = y0, H1, H2, K3, K4, stage state, y_new, stage slope) and the
    pending step ends ``pend`` (times, on-grid and check flags)."""
    u_ext = np.zeros(n_u)
    wk = (u_ext, np.empty(7), np.empty(N_LIE), np.zeros(4), np.empty(2),
          np.empty(7), np.zeros(6), np.zeros(1, dtype=np.int64),
          np.empty(N_XC), np.empty(N_XC), np.empty(7), lag, np.empty(7),
          np.empty(2), faults, np.empty(2), np.empty(7), np.empty(N_XC))
    rk = np.zeros((8, y0.shape[0]))
    rk[0] = y0
    pend = (np.empty(64), np.zeros(64, dtype=np.bool_),
            np.zeros(64, dtype=np.bool_))
    return wk, u_ext, rk, pend


@_jit
def run_loop_k(T_in, U, t_out, y0, cfg, c_plant_lo, c_plant_hi, c_lo, c_hi,
               k0, k1, k2, gains, weights, envelope, rtol, act, noise,
               noise_ts, bias, lag, faults, stops, dt, jumps, beta_index,
               margin, Y, Uo, progress, fail_y):
    """Integrate the fused loop as solve_ivp does with ahvctl.tools.solvers.RK4.

    The steps, the splitting at switches (thrust branch, disturbance jumps;
    ``beta_index < 0``: no thrust switch) and the order of every
    floating-point operation are those of :class:`ahvctl.tools.solvers.RK4`
    driven by ``ct.input_output_response`` over the scheduled interconnect,
    so the states on ``t_out`` equal simulate()'s.  Fills ``Y`` (states)
    and ``Uo`` (delta_e, beta_c, delta_e_cmd, beta_c_cmd, delta_e_eff,
    beta_c_eff) row by row; ``progress`` = [rows written, time of
    failure, step start, step end], ``fail_y`` the state at which the
    control law failed; ``lag`` the sensor lag's time constants (7; 0: not
    lagged); ``faults`` the fault table (0 rows: none), ``stops`` its
    resets (rows: time, fault row; in the order RK4 applies them: a step
    ends at each and the hold is set after it, as RK4's ``stops``).
    Returns a status (ST_*).

    The outputs at a row are those of the loop at (t_out[row], Y[row]);
    where that is a step's start (t, y) exactly -- a row on the step's
    start, or a row snapped to the end of the previous step -- they are
    the ones its first stage computed (the same operations on the same
    numbers); the others are computed after the integration, as
    python-control does.

    This function allocates the work arrays; ``_run_loop_impl`` (compiled
    without reference counting) integrates.
    """
    n_sw = (1 if beta_index >= 0 else 0) + jumps.shape[0]
    wk, u_ext, rk, pend = _work_arrays(U.shape[0], y0, lag, faults)
    return _run_loop_impl(
        T_in, U, t_out, cfg, c_plant_lo, c_plant_hi, c_lo, c_hi, k0, k1, k2,
        gains, weights, envelope, rtol, act, noise, noise_ts, bias, stops,
        dt, jumps, beta_index, margin, Y, Uo, progress, fail_y, wk,
        u_ext[2:], rk, pend, np.full(max(n_sw, 1), -10**9),
        np.zeros(t_out.shape[0], dtype=np.bool_), np.zeros(5, dtype=np.int64))


@_jit_inline
def _rk4_step_to(t, t0, t_bound, merge_tol, dt, T_in, U, t_out, cfg, par,
                 stops, jumps, beta_index, margin, Uo, progress, fail_y, wk,
                 dist, rk, pend, last_split, have_out, ist, outputs):
    """One step of ahvctl.tools.solvers.RK4 from (t, rk[0]): the rest of a
    step split at a switch, or the next grid step (cut at the next stop),
    split again where it crosses a switch; the stops it reaches applied
    after it.  Leaves the step's stages in rk (H1, H2, K3, K4, y_new);
    ``ist`` = [steps on the grid, pending ends, next stop, snapped row,
    next output row] (updated).  With ``outputs``, stage 0 stores the
    outputs of an output row at t (run_loop_k).  ``par``: the loop's
    parameters (c_plant_lo, c_plant_hi, c_lo, c_hi, k0, k1, k2, gains,
    weights, envelope, rtol, act, noise, noise_ts, bias), one argument so
    that a call has fewer than 30 (numba inlines no call with more: Python
    passes them as a tuple).  Returns (status, t_new)."""
    (c_plant_lo, c_plant_hi, c_lo, c_hi, k0, k1, k2, gains, weights,
     envelope, rtol, act, noise, noise_ts, bias) = par
    n_sw = (1 if beta_index >= 0 else 0) + jumps.shape[0]
    check_any = n_sw > 0
    pend_t, pend_grid, pend_check = pend
    nx = rk.shape[1]
    y, H1, H2, K3, K4, ys, y_new, f = (rk[0], rk[1], rk[2], rk[3], rk[4],
                                       rk[5], rk[6], rk[7])
    res, u_pl, u_eff = wk[3], wk[4], wk[13]
    k, n_pend, n_stop = ist[0], ist[1], ist[2]
    progress[2] = t
    if n_pend > 0:
        t_new = pend_t[0]
        on_grid = pend_grid[0]
        check = pend_check[0]
        for i in range(n_pend - 1):
            pend_t[i] = pend_t[i + 1]
            pend_grid[i] = pend_grid[i + 1]
            pend_check[i] = pend_check[i + 1]
        n_pend -= 1
    else:
        t_new = t0 + (k + 1) * dt
        if t_bound - t_new <= merge_tol:
            t_new = t_bound
        on_grid = True
        check = check_any
    if n_stop < stops.shape[0] and t_new - stops[n_stop, 0] > merge_tol:
        # the step would pass a stop: end it there, the rest after
        for i in range(n_pend - 1, -1, -1):
            pend_t[i + 1] = pend_t[i]
            pend_grid[i + 1] = pend_grid[i]
            pend_check[i + 1] = pend_check[i]
        pend_t[0], pend_grid[0], pend_check[0] = t_new, on_grid, check
        n_pend += 1
        t_new, on_grid, check = stops[n_stop, 0], False, check_any
    for _ in range(12):
        progress[3] = t_new
        h = t_new - t
        h2 = 0.5 * h
        t_mid = t + h2
        # the stages of RK4._attempt, element by element (the same
        # operations as its numpy expressions, without temporaries)
        for stage in range(4):
            if stage == 0:
                ts, yi = t, y
            elif stage == 3:
                ts, yi = t_new, ys
            else:
                ts, yi = t_mid, ys
            st = loop_rhs_to(ts, yi, T_in, U, cfg, c_plant_lo,
                             c_plant_hi, c_lo, c_hi, k0, k1, k2, gains,
                             weights, envelope, rtol, act, noise,
                             noise_ts, bias, wk, dist, f)
            if st != 0:
                progress[1] = ts
                copy_k(fail_y, yi)
                return st, t_new
            if stage == 0 and outputs:
                start_outputs_k(t, t_out, Uo, have_out, ist, u_pl, res,
                                u_eff)
            stage_sums_k(stage, h, h2, nx, y, f, H1, H2, K3, K4, ys, y_new)
        finite = True
        for j in range(nx):
            if not np.isfinite(y_new[j]):
                finite = False
        if not finite:
            progress[1] = t
            return ST_DIVERGED, t_new
        if not check:
            break
        best_n, pa, pb, a_in, b_in = split_k(t, t_new, h, k, dt, rk,
                                               last_split, jumps,
                                               beta_index, margin)
        if best_n < 0:
            break
        last_split[best_n] = k
        if not a_in and not b_in:
            break
        # pending[:0] = rest + [(t_new, on_grid, True)]
        add = 2 if (a_in and b_in) else 1
        if n_pend + add > pend_t.shape[0]:      # cannot happen in
            progress[1] = t                     # practice: 12 splits
            return ST_DIVERGED, t_new                  # per step at most
        for i in range(n_pend - 1, -1, -1):
            pend_t[i + add] = pend_t[i]
            pend_grid[i + add] = pend_grid[i]
            pend_check[i + add] = pend_check[i]
        if add == 2:
            pend_t[0], pend_grid[0], pend_check[0] = pb, False, False
        pend_t[add - 1] = t_new
        pend_grid[add - 1] = on_grid
        pend_check[add - 1] = True
        n_pend += add
        if a_in:
            t_new, on_grid, check = pa, False, True
        else:
            t_new, on_grid, check = pb, False, False
    if on_grid:
        k += 1
    while n_stop < stops.shape[0] and \
            t_new - stops[n_stop, 0] >= -merge_tol:
        st = _reset_k(t_new, y_new, n_stop, stops, T_in, U, cfg, c_lo,
                      c_hi, gains, weights, envelope, rtol, act, noise,
                      noise_ts, bias, wk)
        if st != 0:
            progress[1] = t_new
            copy_k(fail_y, y_new)
            return st, t_new
        n_stop += 1
    ist[0], ist[1], ist[2] = k, n_pend, n_stop
    return 0, t_new


@_jit_noref
def _rk4_step_k(t, t0, t_bound, merge_tol, dt, T_in, U, t_out, cfg,
                c_plant_lo, c_plant_hi, c_lo, c_hi, k0, k1, k2, gains,
                weights, envelope, rtol, act, noise, noise_ts, bias, stops,
                jumps, beta_index, margin, Uo, progress, fail_y, wk, dist, rk,
                pend, last_split, have_out, ist, outputs):
    """_rk4_step_to as a call, one step a call (the sampled driver: a
    grid interval is a step or a few)."""
    par = (c_plant_lo, c_plant_hi, c_lo, c_hi, k0, k1, k2, gains, weights,
           envelope, rtol, act, noise, noise_ts, bias)
    return _rk4_step_to(t, t0, t_bound, merge_tol, dt, T_in, U, t_out, cfg,
                        par, stops, jumps, beta_index, margin, Uo, progress,
                        fail_y, wk, dist, rk, pend, last_split, have_out, ist,
                        outputs)


@_jit_noref
def rk4_advance_k(t, t_stop, t0, t_bound, merge_tol, dt, T_in, U, t_out,
                   cfg, c_plant_lo, c_plant_hi, c_lo, c_hi, k0, k1, k2, gains,
                   weights, envelope, rtol, act, noise, noise_ts, bias, stops,
                   jumps, beta_index, margin, Y, Uo, progress, fail_y, wk,
                   dist, rk, pend, last_split, have_out, ist):
    """The steps of _rk4_step_to from (t, rk[0]) while t < t_stop, each
    step's end copied into rk[0], and the rows of t_out that a step
    passes filled in ``Y`` from its dense output (solve_ivp's t_eval; it
    snaps to the step's ends): run_loop_k's integration in one call, the
    step inlined (a call a step passed some 40 arguments, arrays as seven
    words each).  ``ist[4]``: the next row.  Returns (status, t): the time
    reached, or, with a status, the end of the step that failed."""
    par = (c_plant_lo, c_plant_hi, c_lo, c_hi, k0, k1, k2, gains, weights,
           envelope, rtol, act, noise, noise_ts, bias)
    y, y_new = rk[0], rk[6]
    row = ist[4]
    while t < t_stop:
        ist[4] = row
        st, t_new = _rk4_step_to(t, t0, t_bound, merge_tol, dt, T_in, U,
                                 t_out, cfg, par, stops, jumps, beta_index,
                                 margin, Uo, progress, fail_y, wk, dist, rk,
                                 pend, last_split, have_out, ist, True)
        if st != 0:
            return st, t_new
        row, ist[3] = dense_rows_k(t, t_new, row, t_out, Y, rk, progress,
                                    ist[3])
        t = t_new
        copy_k(y, y_new)
    ist[4] = row
    return 0, t


@_jit_noref
def _run_loop_impl(T_in, U, t_out, cfg, c_plant_lo, c_plant_hi, c_lo, c_hi,
                   k0, k1, k2, gains, weights, envelope, rtol, act, noise,
                   noise_ts, bias, stops, dt, jumps, beta_index, margin, Y,
                   Uo, progress, fail_y, wk, dist, rk, pend, last_split,
                   have_out, ist):
    """run_loop_k's integration, in the work arrays it allocated: ``wk``
    (see loop_signals_to), ``dist`` = wk[0][2:], ``rk`` rows y (the
    initial state), H1, H2, K3, K4, stage state, y_new, stage slope;
    ``pend`` the pending step ends (times, on-grid and check flags);
    ``last_split`` (-10**9 per switch), ``have_out`` (False per row),
    ``ist`` the steps' integer state (rk4_advance_k)."""
    t0 = t_out[0]
    t_bound = t_out[t_out.shape[0] - 1]
    merge_tol = 1e-9 * dt + 16.0 * 2.220446049250313e-16 * max(abs(t0),
                                                               abs(t_bound))
    y = rk[0]
    t = t0
    row = 0
    # python-control evaluates the output at t0 first (its size)
    st = loop_signals_call(t, y, T_in, U, cfg, c_lo, c_hi, gains, weights,
                           envelope, rtol, act, noise, noise_ts, bias, wk)
    if st != 0:
        progress[1] = t
        copy_k(fail_y, y)
        return st
    n_stop = 0              # resets at t0 set the initial state
    while n_stop < stops.shape[0] and stops[n_stop, 0] == t0:
        st = _reset_k(t0, y, n_stop, stops, T_in, U, cfg, c_lo, c_hi,
                      gains, weights, envelope, rtol, act, noise, noise_ts,
                      bias, wk)
        if st != 0:
            progress[1] = t0
            copy_k(fail_y, y)
            return st
        n_stop += 1
    ist[0], ist[1], ist[2], ist[3], ist[4] = 0, 0, n_stop, -1, row
    st, t = rk4_advance_k(
        t, t_bound, t0, t_bound, merge_tol, dt, T_in, U, t_out, cfg,
        c_plant_lo, c_plant_hi, c_lo, c_hi, k0, k1, k2, gains, weights,
        envelope, rtol, act, noise, noise_ts, bias, stops, jumps, beta_index,
        margin, Y, Uo, progress, fail_y, wk, dist, rk, pend, last_split,
        have_out, ist)
    if st != 0:
        return st
    return row_outputs_k(T_in, U, t_out, cfg, c_lo, c_hi, gains, weights,
                         envelope, rtol, act, noise, noise_ts, bias, Y, Uo,
                         progress, fail_y, wk, have_out)


@_jit_noref
def row_outputs_k(T_in, U, t_out, cfg, c_lo, c_hi, gains, weights, envelope,
                  rtol, act, noise, noise_ts, bias, Y, Uo, progress, fail_y,
                  wk, have_out):
    """The outputs of a finished run: the controller (and limits) at each
    row no step's start gave (not ``have_out``), as sys._out does.
    Returns the status (with a failure's time and state in progress[1],
    fail_y)."""
    for i in range(t_out.shape[0]):
        if have_out[i]:
            continue
        st = loop_signals_call(t_out[i], Y[i], T_in, U, cfg, c_lo, c_hi,
                               gains, weights, envelope, rtol, act, noise,
                               noise_ts, bias, wk)
        if st != 0:
            progress[1] = t_out[i]
            copy_k(fail_y, Y[i])
            return st
        store_outputs_k(Uo, i, wk[4], wk[3], wk[13])
    return ST_OK


# --- the sampled-data loop -------------------------------------------------
#: Entries of the sampled driver's ``scfg`` (int64): the observer (M_*),
#: one sample of computation delay, whether the NDO reads the actuators'
#: output or their model's (else the held commands), the offset of the
#: delay states in the discrete state; a rival's kind code (0: eq. 18),
#: the offset and number of its states in the discrete state.
SCFG_METHOD, SCFG_DELAY, SCFG_NDO_ACTUAL, SCFG_DELAY_AT = 0, 1, 2, 3
SCFG_RIVAL, SCFG_RIVAL_AT, SCFG_RIVAL_N = 4, 5, 6
N_SCFG = 7
#: Observers of the sampled loop: none (the baseline), the discrete NDOs
#: (ahvctl.blocks.discrete), the continuous NDO in the continuous part.
M_NONE, M_EXPLICIT, M_IMPLICIT, M_CONTINUOUS = 0, 1, 2, 3


@_jit_inline
def _measured_of(cfg, y, wk):
    """The reading loop_signals_to formed last (what the controller and
    the observer read): after the sensor faults, the lag, the noise, or
    the state itself."""
    if cfg[CFG_SENSOR_FAULTS]:
        return wk[12]
    if cfg[CFG_LAG]:
        return wk[10]
    if cfg[CFG_NOISE]:
        return wk[1]
    return y


@_jit_inline
def _known_part_to(x, u, c_lo, c_hi, xc, zero6, F):
    """ahvctl.blocks.discrete.known_part into F[0:7] (the nominal model's
    right side, d = 0; rows XBAR_INDEX are the known part)."""
    c = c_lo if x[5] < THRUST_SWITCH else c_hi
    rhs_to(x, u, zero6, c, xc, F)


@_jit_noref
def _sampled_ndo_rhs_k(s, x, ue, k0, k1, k2, c_lo, c_hi, xc, zero6, F,
                       out):
    """ndo_rhs_to of a state at offset 0 as a call (the explicit NDO's
    update)."""
    ndo_rhs_to(s, 0, x, ue, k0, k1, k2, c_lo, c_hi, xc, zero6, F, out, 0)


@_jit_noref
def _known_part_call(x, u, c_lo, c_hi, xc, zero6, F):
    """_known_part_to as a call."""
    _known_part_to(x, u, c_lo, c_hi, xc, zero6, F)


@_jit_noref
def _discrete_output_k(scfg, xd, xs, y, ndo_at, Ts, k0, k1, k2, c_lo, c_hi,
                       xc_s, zero6, F, zs, out):
    """The discrete observer's output at a sample into out (18: w_hat,
    xbar_hat, w_dot_hat) and, for the implicit one, its state after the
    sample into zs (ahvctl.blocks.discrete: the blocks' output
    functions)."""
    method = scfg[SCFG_METHOD]
    if method == M_EXPLICIT:
        for i in range(18):
            out[i] = xd[i]
    elif method == M_IMPLICIT:
        for i in range(18):
            zs[i] = xd[i]
        if xd[26] != 0.0:       # a sample was processed: step to this one
            _known_part_call(xs, xd[24:26], c_lo, c_hi, xc_s, zero6, F)
            for i in range(6):
                j = XBAR_INDEX[i]
                zs[i], zs[6 + i], zs[12 + i] = implicit_ndo_step(
                    xd[i], xd[6 + i], xd[12 + i], 0.5 * (xd[18 + i] + F[j]),
                    xs[j], Ts, k0[i], k1[i] * sqrt(k0[i]), k2[i])
        for i in range(6):
            out[6 + i] = zs[i]
            out[i] = zs[6 + i] + 0.5 * Ts * zs[12 + i]
            out[12 + i] = zs[12 + i]
    elif method == M_CONTINUOUS:
        for i in range(18):
            out[i] = y[ndo_at + i]
    else:
        for i in range(18):
            out[i] = 0.0


@_jit
def run_sampled_k(T, per, yr, D, y0, xd0, held0, cfg, scfg, c_plant_lo,
                  c_plant_hi, c_lo, c_hi, k0, k1, k2, gains, weights,
                  envelope, rtol, act, noise, noise_ts, bias, lag, faults,
                  stops, sstops, dt, Ts, jumps, beta_index, margin, Y, Xd, Uo,
                  Wo, progress, fail_y):
    """The sampled-data loop as ahvctl.sim.sampled.simulate_sampled runs it.

    At each sample (every ``per`` steps of the grid ``T``) the continuous
    part's signals are sampled, the discrete observer (``scfg``) and the
    law of eq. (18) give the commands, held (ZOH) over the sample, and the
    discrete states advance; the continuous part (plant, actuators, faults,
    sensors, sensor lag, the continuous NDO) is integrated with the RK4
    steps of ahvctl.tools.solvers.RK4 (``_rk4_step_k``: switches, stops),
    its disturbance from the stage table ``D`` (stage_disturbance_to).
    ``sstops``: the resets at samples (rows: grid index, fault row),
    applied after the sample's hold; ``stops`` the others (time, fault
    row).  Fills, per grid point, ``Y`` (continuous state), ``Xd``
    (discrete state, as held), ``Uo`` (delta_e, beta_c, the held
    commands, delta_e_eff, beta_c_eff), ``Wo`` (the observer's 18 outputs,
    as held); ``progress``, ``fail_y`` as run_loop_k.  Returns a status
    (ST_*).

    This function allocates the work arrays; ``_run_sampled_impl``
    (compiled without reference counting) runs the loop.
    """
    n_sw = (1 if beta_index >= 0 else 0) + jumps.shape[0]
    nd = xd0.shape[0]
    wk, u_ext, rk, pend = _work_arrays(8, y0, lag, faults)
    sd = np.zeros((2, max(nd, 27)))
    for i in range(nd):
        sd[0, i] = xd0[i]
    sw = (np.empty(7), np.empty(N_XC), np.empty(7), np.empty(18),
          np.empty(18), np.empty(4), np.empty(N_LIE), np.empty(2),
          np.empty(18), np.empty(2))
    return _run_sampled_impl(
        T, per, yr, D, held0, cfg, scfg, c_plant_lo, c_plant_hi, c_lo, c_hi,
        k0, k1, k2, gains, weights, envelope, rtol, act, noise, noise_ts,
        bias, stops, sstops, dt, Ts, jumps, beta_index, margin, Y, Xd, Uo,
        Wo, progress, fail_y, wk, u_ext[2:], rk, pend,
        np.full(max(n_sw, 1), -10**9), np.zeros(1, dtype=np.bool_),
        np.zeros(5, dtype=np.int64), sd, sw, nd)


@_jit_noref
def _run_sampled_impl(T, per, yr, D, held0, cfg, scfg, c_plant_lo,
                      c_plant_hi, c_lo, c_hi, k0, k1, k2, gains, weights,
                      envelope, rtol, act, noise, noise_ts, bias, stops,
                      sstops, dt, Ts, jumps, beta_index, margin, Y, Xd, Uo,
                      Wo, progress, fail_y, wk, dist, rk, pend, last_split,
                      have_out, ist, sd, sw, nd):
    """run_sampled_k's loop, in the work arrays it allocated: ``sd`` rows
    the discrete state and its next value; ``sw`` the sample's work arrays
    (sampled reading, its x_calls, F, the observer's state after the
    sample and outputs, the law's result, Lie terms, the law's commands,
    the observer's rate, its input)."""
    m = T.shape[0]
    t0 = 0.0
    t_bound = T[m - 1]
    merge_tol = 1e-9 * dt + 16.0 * 2.220446049250313e-16 * max(abs(t0),
                                                               abs(t_bound))
    eps = 1e-9 * dt
    nx = rk.shape[1]
    y, y_new = rk[0], rk[6]
    res, u_pl, u_eff, hint, zero6 = wk[3], wk[4], wk[13], wk[7], wk[6]
    xd, xd_next = sd[0], sd[1]
    xs, xc_s, F, zs, out, law, lt, u_law, fw, u_ndo = sw
    res[0] = held0[0]
    res[1] = held0[1]
    ndo_at = cfg[CFG_NDO_AT]
    delay_at = scfg[SCFG_DELAY_AT]
    ist[0], ist[1], ist[2], ist[3], ist[4] = 0, 0, 0, -1, 0
    n_s = 0
    t = t0
    for j in range(m):
        tj = T[j]
        hint[0] = j if j < m - 1 else m - 2
        if j % per == 0:
            # the continuous part's signals with the hold so far
            loop_signals_call(tj, y, T, D, cfg, c_lo, c_hi, gains, weights,
                              envelope, rtol, act, noise, noise_ts, bias, wk)
            x = _measured_of(cfg, y, wk)
            for i in range(7):
                xs[i] = x[i]
            x_calls_to(xs, xc_s)
            _discrete_output_k(scfg, xd, xs, y, ndo_at, Ts, k0, k1, k2, c_lo,
                               c_hi, xc_s, zero6, F, zs, out)
            if scfg[SCFG_RIVAL]:
                st = _rival_law_call(scfg[SCFG_RIVAL], xs, yr[j], xd,
                                     scfg[SCFG_RIVAL_AT], gains, c_lo, c_hi,
                                     envelope, rtol, xc_s, lt, law)
            else:
                st = _law_k(xs, yr[j], out, 0, gains, weights, c_lo, c_hi,
                            envelope, rtol, xc_s, lt, law)
            if st != 0:
                progress[1] = tj
                copy_k(fail_y, y)
                return st
            u_law[0] = law[0]
            u_law[1] = law[1]
            if scfg[SCFG_DELAY]:
                res[0] = xd[delay_at]
                res[1] = xd[delay_at + 1]
            else:
                res[0] = u_law[0]
                res[1] = u_law[1]
            if scfg[SCFG_NDO_ACTUAL]:   # what the actuators give now
                loop_signals_call(tj, y, T, D, cfg, c_lo, c_hi, gains,
                                  weights, envelope, rtol, act, noise,
                                  noise_ts, bias, wk)
                u_src = wk[15] if cfg[CFG_MODEL] else u_pl  # (or their model)
                u_ndo[0] = u_src[0]
                u_ndo[1] = u_src[1]
            else:
                u_ndo[0] = res[0]
                u_ndo[1] = res[1]
            for i in range(nd):
                xd_next[i] = xd[i]
            if scfg[SCFG_RIVAL]:        # forward Euler of the rival's states
                a = scfg[SCFG_RIVAL_AT]
                rival_rhs_to(scfg[SCFG_RIVAL], xs, yr[j], xd, a, gains, lt,
                             law, fw, 0)
                for i in range(scfg[SCFG_RIVAL_N]):
                    xd_next[a + i] = xd[a + i] + Ts * fw[i]
            method = scfg[SCFG_METHOD]
            if method == M_EXPLICIT:
                _sampled_ndo_rhs_k(xd, xs, u_ndo, k0, k1, k2, c_lo, c_hi,
                                   xc_s, zero6, F, fw)
                for i in range(18):
                    xd_next[i] = xd[i] + Ts * fw[i]
            elif method == M_IMPLICIT:
                for i in range(18):
                    xd_next[i] = zs[i]
                _known_part_call(xs, u_ndo, c_lo, c_hi, xc_s, zero6, F)
                for i in range(6):
                    xd_next[18 + i] = F[XBAR_INDEX[i]]
                xd_next[24] = u_ndo[0]
                xd_next[25] = u_ndo[1]
                xd_next[26] = 1.0
            if scfg[SCFG_DELAY]:
                xd_next[delay_at] = u_law[0]
                xd_next[delay_at + 1] = u_law[1]
            # resets at this sample, after its hold
            while n_s < sstops.shape[0] and sstops[n_s, 0] == j:
                st = _reset_k(tj, y, n_s, sstops, T, D, cfg, c_lo, c_hi,
                              gains, weights, envelope, rtol, act, noise,
                              noise_ts, bias, wk)
                n_s += 1
        # the outputs at the grid point (the hold as it is now)
        loop_signals_call(tj, y, T, D, cfg, c_lo, c_hi, gains, weights,
                          envelope, rtol, act, noise, noise_ts, bias, wk)
        store_outputs_k(Uo, j, u_pl, res, u_eff)
        for i in range(18):
            Wo[j, i] = out[i]
        for i in range(nx):
            Y[j, i] = y[i]
        for i in range(nd):
            Xd[j, i] = xd[i]
        progress[0] = j + 1
        if j == m - 1:
            break
        hint[0] = j
        while t < T[j + 1] - 0.5 * eps:
            st, t_new = _rk4_step_k(
                t, t0, t_bound, merge_tol, dt, T, D, T, cfg, c_plant_lo,
                c_plant_hi, c_lo, c_hi, k0, k1, k2, gains, weights, envelope,
                rtol, act, noise, noise_ts, bias, stops, jumps, beta_index,
                margin, Uo, progress, fail_y, wk, dist, rk, pend, last_split,
                have_out, ist, False)
            if st != 0:
                return st
            t = t_new
            copy_k(y, y_new)
        if (j + 1) % per == 0:
            for i in range(nd):
                xd[i] = xd_next[i]
    return ST_OK
