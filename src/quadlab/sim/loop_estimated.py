"""The closed loop with sensors and estimators in it, compiled: a block of periods in one call.

:func:`run_estimated_block` is the per-period loop of :func:`quadlab.sim.simulate.simulate` with
:class:`~quadlab.sim.sensing.EstimatedFeedback` for a controller with a compiled law, for every
vehicle of the batch and a block of control periods, with no Python per period. One period
``t_p → t_{p+1}``, in the order of the Python loop (``docs/simulation.md``):

1. RK4 substeps ``1 … n_mid`` (:func:`~quadlab.sim.integrate.rk4_zoh_rows_scratch`) with the
   applied input of sample ``p``; the mid-period IMU sample (200 Hz) on that state
   (:func:`~quadlab.sensors.kernels.imu_measure_rows`, the true derivative from
   :func:`~quadlab.model.dynamics.dynamics_rows`); a frozen vehicle is shown its held state;
2. the remaining substeps, the divergence check and freezing;
3. at ``t_{p+1}``: mocap, IMU and magnetometer (:mod:`quadlab.sensors.kernels`), then the whole
   estimation pipeline (:func:`~quadlab.estimation.kernels.pipeline_period`: attitude filter at
   both IMU sub-samples, velocity filter, jerk filter);
4. the controller (:func:`~quadlab.control.kernels.control_row`) on that estimate, the
   non-finite-command freeze, and the actuation chain (:func:`~quadlab.sim.loop.actuate_row`).

The sensor noise comes in as pre-drawn standard normals, one array per draw of a period (the
caller draws them from the run's ``Generator`` in the order of the Python loop, so the same seed
gives the same numbers). The kernel raises nothing: where the Python loop would raise (a
pipeline timeout or singularity, a non-finite estimate) it stops and returns the sample index,
and the caller re-runs the loop in Python, which raises the exact error.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from quadlab._numba_cache import refresh_stale_cache
from quadlab.control.kernels import control_row
from quadlab.estimation.kernels import pipeline_period
from quadlab.model.effects import dynamics_fx_rows
from quadlab.sensors.kernels import imu_measure_rows, magnetometer_measure_rows, mocap_measure_rows
from quadlab.sim.effects import delay_row, rk4_fx_rows_scratch, state_delay_rows
from quadlab.sim.integrate import divergence_rows
from quadlab.sim.loop import COMMAND_NONFINITE, actuate_row

__all__ = ["run_estimated_block", "BLOCK_DONE"]

#: Return value of :func:`run_estimated_block` when every period of the block ran.
BLOCK_DONE = -1


@njit(cache=True)
def _copy_rows(dst, src):  # pragma: no cover - compiled
    """``dst[:, :] = src`` as a loop (the slice form compiles a shape check's error message)."""
    for i in range(dst.shape[0]):
        for j in range(dst.shape[1]):
            dst[i, j] = src[i, j]


@njit(cache=True)
def _control_sample(
    k, kind, G, FB, ovr, prm, zeta, held, y_prev, comp, started, xh, acc, jerk, use_aux, ref,
    times, unmix, mix, lo, hi, poly, pwm_min, pwm_max, u, flag, u_hold, f_hold,
    u_cmd, u_app, pwm, sat, cflags, t_div, cause, frozen, delay, fifo,
):  # fmt: skip  # pragma: no cover - compiled
    """Sample ``k``: controller on the estimate ``xh`` (and ``acc``, ``jerk``), the freeze of a
    non-finite command, the link delay (``delay``, ``fifo``: :func:`quadlab.sim.effects.delay_row`),
    actuation; records ``u_cmd``, ``u_app``, ``pwm``, ``sat``, ``cflags``."""
    n = xh.shape[0]
    ud = np.empty(4)
    # The reference as a writable array, as the true-state loop passes it: a read-only one
    # would compile control_row (every law) a second time.
    ref_w = np.empty((n, 4))
    for i in range(n):
        for j in range(4):
            ref_w[i, j] = ref[i, j]
    for i in range(n):
        control_row(
            kind, i, G, FB, ovr, prm, zeta, held, y_prev, comp, started,
            xh, acc, jerk, use_aux, use_aux, ref_w, u, flag,
        )  # fmt: skip
    for i in range(n):
        finite = True
        for j in range(4):
            if not math.isfinite(u[i, j]):
                finite = False
        if not finite and not frozen[i]:
            t_div[i] = times[k]
            cause[i] = COMMAND_NONFINITE
            frozen[i] = True
        f = flag[i]
        if frozen[i]:
            for j in range(4):
                u[i, j] = u_hold[i, j]
            f = f_hold[i]
        for j in range(4):
            u_hold[i, j] = u[i, j]
        f_hold[i] = f
        delay_row(fifo, k, i, delay[i], u[i], ud)
        actuate_row(ud, i, unmix, mix, lo, hi, poly, pwm_min, pwm_max, u_app[k, i], pwm[k, i],
                    sat[k, i])  # fmt: skip
        for j in range(4):
            u_cmd[k, i, j] = u[i, j]
        cflags[k, i] = f


@njit(cache=True)
def run_estimated_block(
    p0, p1, first,
    kind, G, FB, ovr, prm, zeta, held, y_prev, comp, started, use_aux,
    refs, times, m, Ix, Iy, Iz, g, unmix, mix, lo, hi, poly, pwm_min, pwm_max,
    h, n_mid, n_sub, position_m, velocity_m_s, rate_rad_s,
    sens_rows, imu_noise, imu_par, gravity, sqrt_elapsed, bias, z_mid, z_imu,
    moc_noise, moc_sd, moc_att, z_moc, mag_noise, mag_field, mag_bias, mag_sd, z_mag,
    ps, pm, pflags, ppar, K_vel, K_jerk, jerk,
    x, u_hold, f_hold, imu_last, moc_last, mag_last,
    states, u_cmd, u_app, pwm, sat, cflags, x_hat, acc_hat, jerk_hat, acc_true,
    t_div, cause, frozen,
    kd, tau, delay, motor, fifo, sens_kd, moc_delay, moc_fifo,
):  # fmt: skip  # pragma: no cover - compiled
    """Periods ``p0 … p1 − 1`` of the estimated closed loop (module docstring), in place.

    Parameters
    ----------
    p0, p1 : int
        The block: period ``p`` integrates from sample ``p`` to ``p + 1`` and ends with the
        control of sample ``p + 1``.
    first : bool
        Also run the control of sample 0 first (on ``x_hat[0]``, ``acc_hat[0]``, ``jerk_hat[0]``,
        the estimate the Python feedback made at ``t_0``).
    kind … started
        Controller, as :func:`~quadlab.control.kernels.control_row` (state updated in place);
        ``use_aux``: the estimate carries ``acc`` and ``jerk`` (the jerk filter runs).
    refs (K, N, 4), times (K,), m … pwm_max
        References, sample times (s), plant rows and actuation arrays as
        :func:`~quadlab.sim.loop.run_true_state`.
    h, n_mid, n_sub
        RK4 substep (s), the substep after which the IMU samples mid-period, substeps per period.
    position_m, velocity_m_s, rate_rad_s
        Divergence bounds.
    sens_rows
        ``(m, Ix, Iy, Iz, g)`` rows of the feedback's plant, for the true state derivative the
        accelerometer measures (the feedback's own copy of the physics, as in Python).
    imu_noise … z_imu
        IMU: noise on, ``par (6, 3)`` and ``√elapsed`` of a 5 ms sample
        (``Imu.kernel_par``), gravity (m/s²), the bias state ``(N, 6)`` (in place), normals
        ``(B, N, 12)`` of the mid-period and of the end-of-period samples (``B = p1 − p0``;
        ``(1, N, ·)``, not read, for a sensor without noise).
    moc_noise … z_mag
        Mocap (``moc_att``: it outputs the attitude too; normals ``(B, N, 3|6)``) and
        magnetometer (field, bias, σ (3,) µT; normals ``(B, N, 3)``).
    ps, pm, pflags, ppar, K_vel, K_jerk, jerk
        Pipeline state (in place) and arguments of
        :func:`~quadlab.estimation.kernels.pipeline_period` (``pflags[3]`` set when the mocap
        attitude is the (6.35) filter's measurement); ``jerk`` whether the jerk filter runs.
    x (N, 12), u_hold (N, 4), f_hold (N,)
        True state, held command and held flag (in place).
    imu_last, moc_last, mag_last
        The latest sensor values (written).
    states … acc_true
        Outputs, time-major (K, N, ·); ``acc_hat``/``jerk_hat`` are read and written only with
        ``jerk``.
    t_div, cause, frozen (N,)
        The divergence record.
    kd, tau, delay, motor, fifo, sens_kd
        Higher-order effects (:mod:`quadlab.model.effects`; all zero = off, the same bits):
        rotor drag (1/s) and motor lag (s) per vehicle, the link delay (periods, int), the
        rotors' output ``(N, 4)`` and the delayed commands ``(D + 1, N, 4)`` (both in place),
        and the drag the accelerometer's physics sees (the feedback's plant).
    moc_delay, moc_fifo
        The mocap link delay (periods, (N,) int) and the states on their way ``(D + 1, N, 12)``
        (in place, :func:`quadlab.sim.effects.state_delay_rows`); ``D = 0``: no delay.

    Returns
    -------
    int
        :data:`BLOCK_DONE`, or the sample ``k`` whose observation the Python loop would raise
        at (the pipeline returned a non-zero code, or the estimate is not finite); the state is
        then partly advanced and must be discarded.
    """
    n = x.shape[0]
    x_mid = np.empty((n, 12))
    x_next = np.empty((n, 12))
    xdot = np.empty((n, 12))
    w1 = np.empty((n, 12))
    w2 = np.empty((n, 12))
    w3 = np.empty((n, 12))
    w4 = np.empty((n, 12))
    w5 = np.empty((n, 12))
    us = np.empty((n, 4))
    x_moc = np.empty((n, 12))
    code = np.zeros(n, dtype=np.int64)
    imu_mid = np.empty((n, 6))
    bias_new = np.empty((n, 6))
    gyr = np.empty((2, n, 3))
    acc = np.empty((2, n, 3))
    mag = np.full((2, n, 3), np.nan)  # 100 Hz: nothing at the mid-period IMU sub-sample
    pos = np.empty((n, 3))
    att = np.empty((n, 3))
    yaw = np.zeros(n)
    no_aux = np.zeros((n, 3))
    u = np.empty((n, 4))
    flag = np.zeros(n, dtype=np.bool_)
    has_att = pflags[3] != 0
    sm, sIx, sIy, sIz, sg = sens_rows
    # With ``first``, the pass p = p0 - 1 is the control of sample 0 alone. The control comes
    # after the period in the source so that Numba compiles the period's kernels first: on a
    # first run, a worker compiling the true-state loop meanwhile caches the laws both call.
    for p in range(p0 - 1 if first else p0, p1):
        if p < p0:
            k = 0
            xh = x_hat[0]
            ca = acc_hat[0] if use_aux else no_aux
            cj = jerk_hat[0] if use_aux else no_aux
        else:
            b = p - p0
            k = p + 1
            # a sensor without noise gets one dummy row of normals (never read)
            bm = b if z_mid.shape[0] > b else 0
            bi = b if z_imu.shape[0] > b else 0
            bo = b if z_moc.shape[0] > b else 0
            bg = b if z_mag.shape[0] > b else 0
            ua = u_app[p]
            # 1. to the mid-period IMU instant; a frozen vehicle is shown its held state
            rk4_fx_rows_scratch(
                x, ua, motor, m, Ix, Iy, Iz, g, kd, tau, h, n_mid, x_mid, w1, w2, w3, w4, w5, us
            )
            for i in range(n):
                if frozen[i]:
                    for j in range(12):
                        x_mid[i, j] = x[i, j]
            dynamics_fx_rows(x_mid, motor, sm, sIx, sIy, sIz, sg, sens_kd, xdot)
            imu_measure_rows(
                x_mid, xdot, bias, z_mid[bm], imu_noise, imu_par, gravity, sqrt_elapsed, imu_mid,
                bias_new,
            )  # fmt: skip
            if imu_noise:
                _copy_rows(bias, bias_new)
            # 2. the rest of the period, divergence
            rk4_fx_rows_scratch(
                x_mid, ua, motor, m, Ix, Iy, Iz, g, kd, tau, h, n_sub - n_mid, x_next, w1, w2, w3,
                w4, w5, us,
            )  # fmt: skip
            divergence_rows(x_next, position_m, velocity_m_s, rate_rad_s, code)
            for i in range(n):
                if code[i] != 0 and not frozen[i]:
                    t_div[i] = times[k]
                    cause[i] = code[i]
                    frozen[i] = True
                if not frozen[i]:
                    for j in range(12):
                        x[i, j] = x_next[i, j]
                for j in range(12):
                    states[k, i, j] = x[i, j]
            # 3. sensors at t_k (the input of the period ending there), then the filters
            dynamics_fx_rows(x, motor, sm, sIx, sIy, sIz, sg, sens_kd, xdot)
            for i in range(n):
                for j in range(3):
                    acc_true[k, i, j] = xdot[i, 6 + j]
            if moc_fifo.shape[0] > 1:  # the mocap measures the vehicle of moc_delay periods ago
                state_delay_rows(moc_fifo, k, x, moc_delay, x_moc)
                mocap_measure_rows(x_moc, z_moc[bo], moc_noise, moc_sd, moc_att, moc_last)
            else:
                mocap_measure_rows(x, z_moc[bo], moc_noise, moc_sd, moc_att, moc_last)
            imu_measure_rows(
                x, xdot, bias, z_imu[bi], imu_noise, imu_par, gravity, sqrt_elapsed, imu_last,
                bias_new,
            )  # fmt: skip
            if imu_noise:
                _copy_rows(bias, bias_new)
            magnetometer_measure_rows(
                x, z_mag[bg], mag_noise, mag_field, mag_bias, mag_sd, mag_last
            )
            for i in range(n):
                for j in range(3):
                    acc[0, i, j] = imu_mid[i, j]
                    gyr[0, i, j] = imu_mid[i, 3 + j]
                    acc[1, i, j] = imu_last[i, j]
                    gyr[1, i, j] = imu_last[i, 3 + j]
                    mag[1, i, j] = mag_last[i, j]
                    pos[i, j] = moc_last[i, j]
                    att[i, j] = moc_last[i, 3 + j] if has_att else moc_last[i, j]
            xh = x_hat[k]
            ah = acc_hat[k] if jerk else xh
            jh = jerk_hat[k] if jerk else xh
            rc = pipeline_period(
                ps, pm, pos, gyr, acc, mag, yaw, att, pflags, ppar, K_vel, K_jerk, ps, pm, xh, ah,
                jh,
            )  # fmt: skip
            if rc != 0:
                return k
            for i in range(n):
                for j in range(12):
                    if not math.isfinite(xh[i, j]):
                        return k
                if jerk:
                    for j in range(3):
                        if not (math.isfinite(ah[i, j]) and math.isfinite(jh[i, j])):
                            return k
            ca = ah if use_aux else no_aux
            cj = jh if use_aux else no_aux
        # 4. control and actuation of sample k
        _control_sample(
            k, kind, G, FB, ovr, prm, zeta, held, y_prev, comp, started, xh, ca, cj,
            use_aux, refs[k], times,
            unmix, mix, lo, hi, poly, pwm_min, pwm_max, u, flag, u_hold, f_hold,
            u_cmd, u_app, pwm, sat, cflags, t_div, cause, frozen, delay, fifo,
        )  # fmt: skip
    return BLOCK_DONE


refresh_stale_cache(
    globals(),
    [
        "quadlab.control.kernels",
        "quadlab.control.fl._generated_kernels",
        "quadlab.estimation.attitude_kernels",
        "quadlab.estimation.kalman_kernels",
        "quadlab.estimation.kernels",
        "quadlab.model.dynamics",
        "quadlab.model.effects",
        "quadlab.sensors.kernels",
        "quadlab.sim.effects",
        "quadlab.sim.integrate",
        "quadlab.sim.loop",
    ],
)
