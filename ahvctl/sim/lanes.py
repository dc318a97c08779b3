"""The batch engine's lanes: several samples of one loop in one loop.

``run_lanes_k`` integrates LANES samples of the same loop (the same
scenario and controller, each with its own perturbed plant) together: at
every RK4 stage the generated model arithmetic -- the state's sin/cos,
the control law's Lie terms (eq. 18), the plant's right side and the
observer's model -- is evaluated for all of them at once, on arrays that
hold the samples side by side (``*_lanes`` of the generated module,
entry i of lane k at ``i * LANES + k``, every statement printed once a
lane), a form LLVM's SLP vectoriser turns into vector instructions; so
are the law's last lines (``law_finish_unrolled``: the one-sample
``law_finish_lanes`` printed for LANES samples, for weights of distinct,
ascending rows).  The observer's update is the one-sample kernel's own
code, written for L samples with the samples innermost
(``ndo_update_lanes``).  The rest (the envelope checks, the step's switch
tests, the output rows) is the scalar code of :mod:`ahvctl.sim.fused`,
run once a lane on that lane's numbers.

Two things make the lanes' arithmetic vector code.  The lane kernels
compile with numpy's error model (``_jit_lanes``, ``_jit_inline_lanes``):
numba's default tests every divisor for zero before a division, to raise
ZeroDivisionError, and those branches kept the vectoriser from packing
the Lie terms and the right sides.  Inside the envelope no divisor is
zero (V, R_E + h, the masses and inertias, a decoupling matrix that
passed the singularity test); if one were, a lane would compute inf or
nan and fail as non-finite where the one-sample loop raises.  And the
observer's ``abs(e) ** (2 / 3)`` come from ``pow_k``
(:mod:`ahvctl.tools.pow_kernel`), the maths library's ``pow`` written
out, inlined, where :func:`ahvctl.sim.batch.pow_port_exact` found it to
equal the library's bit for bit (else the library's).

The samples keep their own trajectories bit for bit: the lanes perform,
for each sample, the operations of ``run_loop_k`` in its order.  They
advance together on the step grid; a sample whose step crosses a switch
(the thrust branch; the disturbance jumps) leaves the lanes for that
step: ``rk4_advance_k`` redoes it from its start alone (the same first
attempt, then the split) up to the next grid point, where the sample
joins the others again.  A sample that fails (envelope, singular
decoupling matrix, a non-finite state) drops out with the status,
time and state ``run_loop_k`` would report; its lane then computes on
the initial state, and the result is not used.

The lanes run the continuous loop of the named controllers of eq. (18)
-- the NDO or none, ideal actuators, exact measurements, no faults
(:func:`ahvctl.sim.batch.lanes_apply` says which loops): the loops of
``ahvctl montecarlo`` and ``sweep`` by default.  The engine runs every
other loop one sample at a time.

As for :mod:`ahvctl.sim.fused`, the code below the ``kernels`` marker is
compiled in the generated module; importing this file binds the
plain-Python forms.
"""

import numpy as np

from ..blocks.kernels import (  # noqa: F401 - the generated module's names
    ENVELOPE_INDEX,
    LANES,
    N_LIE,
    N_XC,
    THRUST_SWITCH,
    law_finish_unrolled,
    lie_terms_lanes,
    ndo_update_lanes,
    rhs_lanes,
    x_calls_lanes,
)
from .fused import (  # noqa: F401 - as generated
    CFG_NDO,
    CFG_NDO_AT,
    ST_DIVERGED,
    copy_k,
    dense_rows_at_k,
    rk4_advance_k,
    split_k,
    switch_value_k,
    start_outputs_k,
    stage_sums_k,
    row_outputs_k,
    input_to,
    loop_signals_call,
)

__all__ = ["run_lanes_k"]


def _jit(f):            # in the generated module: numba.njit and its forms
    return f


_jit_inline = _jit_noref = _jit_lanes = _jit_inline_lanes = _jit


# --- kernels ---
# The batch engine's lanes (from ahvctl/sim/lanes.py).


# The generated lane kernels as calls: compiled alone, each is one long
# block of arithmetic the SLP vectoriser packs well (inlined into the
# driver, the lie terms ran three times slower).
@_jit_lanes
def _x_calls_lanes_k(X, XC):
    x_calls_lanes(X, XC)


@_jit_lanes
def _lie_terms_lanes_k(X, C, XC, LT):
    lie_terms_lanes(X, C, XC, LT)


@_jit_lanes
def _rhs_lanes_k(X, U, D, C, XC, F):
    rhs_lanes(X, U, D, C, XC, F)


@_jit_inline
def _wk_of(W, k):
    """Lane k's work arrays in the layout of loop_signals_to's ``wk``
    (rows of the lanes' arrays W; the sensor lag's constants and the fault
    table are the same for all lanes)."""
    return (W[0][k], W[1][k], W[2][k], W[3][k], W[4][k], W[5][k], W[6][k],
            W[7][k], W[8][k], W[9][k], W[10][k], W[11], W[12][k], W[13][k],
            W[14], W[15][k], W[16][k], W[17][k])


@_jit_inline
def _lanes_rhs_to(ts, YS, T_in, U, cfg, CP_LO, CP_HI, c_lo, c_hi, k0, k1,
                  k2, gains, weights, envelope, rtol, y0, live, lw, W, FL,
                  st, written_pow):
    """loop_rhs_to of the lanes at ts: the right sides of the stage states
    YS (lane-minor) into FL, each live lane's law status into st (0 ok, 1
    envelope, 2 singular), its law's result, plant input and effective
    input into its rows of W (as loop_signals_to leaves them in wk).  A
    lane that is not live or whose state is outside the envelope is
    computed on y0 instead (its result unused).  ``lw``: the lanes' work
    arrays (run_lanes_k); ``written_pow``: the observer's powers from
    pow_k (ndo_update_lanes)."""
    L = LANES
    (u_ext, hint, XS, XC, LT, CL, CP, UL, FN, branch, RL, zero6) = lw
    RES, UPL, UEFF = W[3], W[4], W[13]
    nx = y0.shape[0]
    input_to(T_in, U, ts, u_ext, hint)
    all_ok = True
    for k in range(L):
        st[k] = 0
        ok = live[k]
        if ok:
            for n in range(len(ENVELOPE_INDEX)):
                v = YS[ENVELOPE_INDEX[n] * L + k]
                if not (envelope[2 * n] <= v <= envelope[2 * n + 1]):
                    st[k] = 1
                    ok = False
                    break
        if not ok:
            all_ok = False
    if all_ok:
        XS = YS
    else:
        for k in range(L):
            good = live[k] and st[k] == 0
            for j in range(nx):
                XS[j * L + k] = YS[j * L + k] if good else y0[j]
    for k in range(L):
        # the branch's constants: the controller's (nominal) and the plant's
        b = 0 if XS[5 * L + k] < THRUST_SWITCH else 1
        if b != branch[k]:
            branch[k] = b
            cl = c_lo if b == 0 else c_hi
            cp = CP_LO[k] if b == 0 else CP_HI[k]
            for i in range(cl.shape[0]):
                CL[i * L + k] = cl[i]
                CP[i * L + k] = cp[i]
    _x_calls_lanes_k(XS, XC)
    _lie_terms_lanes_k(XS, CL, XC, LT)
    _lanes_law_k(XS, LT, u_ext, cfg, gains, weights, rtol, live, st, RES,
                 UPL, UEFF, UL, RL, zero6)
    _rhs_lanes_k(XS, UL, u_ext[2:], CP, XC, FL)
    if cfg[CFG_NDO]:
        o = cfg[CFG_NDO_AT]
        _rhs_lanes_k(XS, UL, zero6, CL, XC, FN)
        _ndo_lanes_k(XS, o, k0, k1, k2, FN, FL, written_pow)


@_jit_lanes
def _ndo_lanes_k(XS, o, k0, k1, k2, FN, FL, written_pow):
    """The observer's update (ndo_update_lanes) for all lanes, from its
    model's right side FN, into the lanes' slopes FL."""
    ndo_update_lanes(XS, o, XS, k0, k1, k2, FN, FL, o, LANES, written_pow)


@_jit_lanes
def _lanes_law_k(XS, LT, u_ext, cfg, gains, weights, rtol, live, st, RES,
                 UPL, UEFF, UL, RL, zero6):
    """The law's last lines (law_finish_unrolled) for all lanes from their Lie
    terms LT; the live lanes inside the envelope get their status (0 or 2,
    singular) in st and their result in their rows of RES, UPL, UEFF (as
    loop_signals_to leaves them); the plant's inputs, lane-minor, into
    UL.  RL: a work array (4 LANES)."""
    L = LANES
    if cfg[CFG_NDO]:
        singular = law_finish_unrolled(LT, u_ext, XS, cfg[CFG_NDO_AT], L,
                                       1, gains, weights, rtol, RL)
    else:
        singular = law_finish_unrolled(LT, u_ext, zero6, 0, 1, 0, gains,
                                       weights, rtol, RL)
    for k in range(L):
        if live[k] and st[k] == 0:
            if singular & (1 << k):
                st[k] = 2
            res = RES[k]
            for i in range(4):
                if i != 2:
                    res[i] = RL[i * L + k]
            UPL[k, 0] = res[0]
            UPL[k, 1] = res[1]
            UEFF[k, 0] = res[0]
            UEFF[k, 1] = res[1]
        UL[k] = RL[k]
        UL[L + k] = RL[L + k]


@_jit
def run_lanes_k(T_in, U, t_out, y0, cfg, CP_LO, CP_HI, c_lo, c_hi, k0, k1,
                k2, gains, weights, envelope, rtol, act, noise, noise_ts,
                bias, lag, faults, stops, dt, jumps, beta_index, margin, Y,
                Uo, progress, fail_y, n_live, status, written_pow):
    """run_loop_k for LANES samples at once: sample k's plant constants
    CP_LO[k], CP_HI[k], its results in Y[k], Uo[k], progress[k],
    fail_y[k] and status[k] (ST_*), each as run_loop_k gives them; the
    first ``n_live`` lanes are samples (the others idle); ``written_pow``
    (bool): the observer's powers from pow_k, the maths library's pow
    written out (where it equals the library's:
    ahvctl.sim.batch.pow_port_exact), else from the library.  The other
    arguments are run_loop_k's, for a loop the lanes run (see the module
    docstring).  This function allocates the work arrays;
    ``_lanes_impl`` integrates."""
    L = LANES
    nx = y0.shape[0]
    m = t_out.shape[0]
    n_u = U.shape[0]
    n_c = c_lo.shape[0]
    n_sw = (1 if beta_index >= 0 else 0) + jumps.shape[0]
    W = (np.zeros((L, n_u)), np.empty((L, 7)), np.empty((L, N_LIE)),
         np.zeros((L, 4)), np.zeros((L, 2)), np.empty((L, 7)),
         np.zeros((L, 6)), np.zeros((L, 1), dtype=np.int64),
         np.empty((L, N_XC)), np.empty((L, N_XC)), np.empty((L, 7)), lag,
         np.empty((L, 7)), np.zeros((L, 2)), faults, np.empty((L, 2)),
         np.empty((L, 7)), np.empty((L, N_XC)))
    RK = np.zeros((L, 8, nx))
    for k in range(L):
        copy_k(RK[k, 0], y0)
    PEND = (np.empty((L, 64)), np.zeros((L, 64), dtype=np.bool_),
            np.zeros((L, 64), dtype=np.bool_))
    lw = (np.zeros(n_u), np.zeros(1, dtype=np.int64), np.empty(nx * L),
          np.empty(N_XC * L), np.empty(N_LIE * L), np.empty(n_c * L),
          np.empty(n_c * L), np.zeros(2 * L), np.empty(7 * L),
          np.full(L, -1, dtype=np.int64), np.zeros(4 * L), np.zeros(6))
    live = np.zeros(L, dtype=np.bool_)
    for k in range(min(n_live, L)):
        live[k] = True
    return _lanes_impl(
        T_in, U, t_out, y0, cfg, CP_LO, CP_HI, c_lo, c_hi, k0, k1, k2, gains,
        weights, envelope, rtol, act, noise, noise_ts, bias, stops, dt, jumps,
        beta_index, margin, Y, Uo, progress, fail_y, status, W, RK, PEND,
        np.full((L, max(n_sw, 1)), -10**9), np.zeros((L, m), dtype=np.bool_),
        np.zeros((L, 5), dtype=np.int64), lw, np.zeros((8, nx * L)), live,
        np.zeros(L, dtype=np.int64), np.zeros(L, dtype=np.int64),
        written_pow)


@_jit_noref
def _lanes_impl(T_in, U, t_out, y0, cfg, CP_LO, CP_HI, c_lo, c_hi, k0, k1,
                k2, gains, weights, envelope, rtol, act, noise, noise_ts,
                bias, stops, dt, jumps, beta_index, margin, Y, Uo, progress,
                fail_y, status, W, RK, PEND, LS, HO, IST, lw, lr, live, st,
                SPL, written_pow):
    """run_lanes_k's integration in the arrays it allocated: per lane, the
    work arrays of run_loop_k (W: loop_signals_to's wk, RK the stages,
    PEND the pending step ends, LS the last splits, HO the rows with
    outputs, IST the steps' integer state), and the lanes' own: ``lw``
    (_lanes_rhs_to), ``lr`` the stages lane-minor (y, H1, H2, K3, K4,
    stage state, y_new, slope; y holds the lanes' state from step to
    step: a lane's RK is written only when its step may cross a switch),
    SPL the lanes whose step split.  Returns 0."""
    L = LANES
    nx = y0.shape[0]
    n = nx * L
    m = t_out.shape[0]
    t0 = t_out[0]
    t_bound = t_out[m - 1]
    merge_tol = 1e-9 * dt + 16.0 * 2.220446049250313e-16 * max(abs(t0),
                                                               abs(t_bound))
    n_sw = (1 if beta_index >= 0 else 0) + jumps.shape[0]
    check_any = n_sw > 0
    Y0, H1, H2, K3, K4, YS, YN, FL = (lr[0], lr[1], lr[2], lr[3], lr[4],
                                      lr[5], lr[6], lr[7])
    for k in range(L):
        status[k] = 0
        if not live[k]:
            continue
        # python-control evaluates the output at t0 first (run_loop_k)
        s = loop_signals_call(t0, RK[k, 0], T_in, U, cfg, c_lo, c_hi, gains,
                              weights, envelope, rtol, act, noise, noise_ts,
                              bias, _wk_of(W, k))
        if s != 0:
            status[k] = s
            progress[k, 1] = t0
            copy_k(fail_y[k], RK[k, 0])
            live[k] = False
        IST[k, 3] = -1
    # the lanes' state, lane-minor, from step to step (RK[k] is written
    # only for a lane whose step splits)
    for k in range(L):
        y = RK[k, 0]
        for j in range(nx):
            Y0[j * L + k] = y[j]
    t = t0
    while t < t_bound:
        kk = -1
        for k in range(L):
            if live[k]:
                kk = IST[k, 0]
                break
        if kk < 0:
            break
        t_new = t0 + (kk + 1) * dt
        if t_bound - t_new <= merge_tol:
            t_new = t_bound
        h = t_new - t
        h2 = 0.5 * h
        t_mid = t + h2
        for k in range(L):
            if live[k]:
                progress[k, 2] = t
                progress[k, 3] = t_new
        # the stages of RK4._attempt, as in _rk4_step_to, for all lanes
        for stage in range(4):
            if stage == 0:
                ts, src = t, Y0
            elif stage == 3:
                ts, src = t_new, YS
            else:
                ts, src = t_mid, YS
            _lanes_rhs_to(ts, src, T_in, U, cfg, CP_LO, CP_HI, c_lo, c_hi,
                          k0, k1, k2, gains, weights, envelope, rtol, y0,
                          live, lw, W, FL, st, written_pow)
            for k in range(L):
                if live[k] and st[k] != 0:
                    status[k] = st[k]
                    progress[k, 1] = ts
                    for j in range(nx):
                        fail_y[k, j] = src[j * L + k]
                    live[k] = False
            if stage == 0:
                for k in range(L):
                    if live[k]:
                        start_outputs_k(t, t_out, Uo[k], HO[k], IST[k],
                                        W[4][k], W[3][k], W[13][k])
            stage_sums_k(stage, h, h2, n, Y0, FL, H1, H2, K3, K4, YS, YN)
        n_split = 0
        for k in range(L):
            if not live[k]:
                continue
            finite = True
            for j in range(nx):
                if not np.isfinite(YN[j * L + k]):
                    finite = False
            if not finite:
                status[k] = ST_DIVERGED
                progress[k, 1] = t
                live[k] = False
                continue
            rk = RK[k]
            split = False
            if check_any:
                # a switch function changing sign: split_k's candidates
                crossing = False
                for sw in range(n_sw):
                    g0 = switch_value_k(sw, t, Y0, jumps, beta_index, k, L)
                    g1 = switch_value_k(sw, t_new, YN, jumps, beta_index, k,
                                        L)
                    if g0 * g1 < 0.0:
                        crossing = True
                if crossing:
                    for j in range(nx):
                        i = j * L + k
                        rk[0, j] = Y0[i]
                        rk[1, j] = H1[i]
                        rk[2, j] = H2[i]
                        rk[3, j] = K3[i]
                        rk[4, j] = K4[i]
                        rk[6, j] = YN[i]
                    best_n, pa, pb, a_in, b_in = split_k(
                        t, t_new, h, kk, dt, rk, LS[k], jumps, beta_index,
                        margin)
                    if best_n >= 0:
                        if a_in or b_in:
                            split = True
                        else:
                            LS[k, best_n] = kk
            if split:
                # this lane's step crosses a switch: run_loop_k's steps
                # from the step's start (the same attempt, then the
                # split) to the next grid point, alone
                wk = _wk_of(W, k)
                s, _ = rk4_advance_k(
                    t, t_new, t0, t_bound, merge_tol, dt, T_in, U, t_out,
                    cfg, CP_LO[k], CP_HI[k], c_lo, c_hi, k0, k1, k2, gains,
                    weights, envelope, rtol, act, noise, noise_ts, bias,
                    stops, jumps, beta_index, margin, Y[k], Uo[k],
                    progress[k], fail_y[k], wk, wk[0][2:], rk,
                    (PEND[0][k], PEND[1][k], PEND[2][k]), LS[k], HO[k],
                    IST[k])
                if s != 0:
                    status[k] = s
                    live[k] = False
                else:       # its state at t_new: rk[0], into Y0 below
                    SPL[n_split] = k
                    n_split += 1
                continue
            IST[k, 0] = kk + 1
            row, IST[k, 3] = dense_rows_at_k(t, t_new, IST[k, 4], t_out,
                                              Y[k], Y0, H1, H2, K3, K4, YN,
                                              k, L, progress[k], IST[k, 3])
            IST[k, 4] = row
        copy_k(Y0, YN)
        for q in range(n_split):
            k = SPL[q]
            for j in range(nx):
                Y0[j * L + k] = RK[k, 0, j]
        t = t_new
    # outputs: the controller at each row no step's start gave (run_loop_k)
    for k in range(L):
        if live[k]:
            status[k] = row_outputs_k(
                T_in, U, t_out, cfg, c_lo, c_hi, gains, weights, envelope,
                rtol, act, noise, noise_ts, bias, Y[k], Uo[k], progress[k],
                fail_y[k], _wk_of(W, k), HO[k])
    return 0
