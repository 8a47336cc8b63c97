"""Identify a platform from its log: data in (:class:`~flatfloor.identification.data.IdentLog`),
estimates out (:class:`Identification`). No I/O.

Model (the rigid-body model of :mod:`flatfloor.model.platform`, written for least squares)
------------------------------------------------------------------------------------------
Motion capture tracks the marker; the centre of mass sits at ``c`` in the marker frame,
so ``p_marker = p_com - R(theta) c``. Thruster ``i`` pushes with the body acceleration
``g_i = F_i / m`` while its thrust flows: from ``d_open,i`` after its valve command opens
to ``d_close,i`` after it closes (effective delays: a first-order rise or decay of time
constant ``T`` weighs like ``T`` more delay; pose data cannot tell the two apart). Then

    p_marker(t) = P0 + V0 t + B t^2 / 2 + sum_i  g_i-weighted  iint R(theta) a_i  - R(theta(t)) c

with ``a_i(t)`` in {0, 1} the thrust's flow. The total angular momentum
``I thetadot + I_w omega`` changes only by the thrusters' and the floor's torques (the
wheel's motor and bearing friction are internal), so with ``phi = int omega``:

    theta(t) + rho phi(t) = Theta0 + W0 t + Beta t^2 / 2 + sum_i q_i iint a_i,   rho = I_w / I,  q_i = tau_i / I

(the motion capture's latency ``tau_m`` behind the encoder enters as ``- kappa omega``,
``kappa = rho tau_m``: the heading a pose shows is older than the wheel angle beside it),
and the rotor's absolute angle ``psi = theta + phi`` obeys
``I_w psiddot = k tau_cmd - b omega - c_f sign(omega)`` (motor gain, viscous and Coulomb friction).

The floor's push
----------------
The push the map predicts (``floor``: its torque taken about the centre of mass,
where the push acts) enters with a gain estimated jointly, one for translation and
one for rotation (``floor_gain``): a floor whose relief differs from its map in scale
(the hardware reality's is 1.7 times its map's) pushes harder where the pulses move the
platform, which the thrust estimates would otherwise absorb; the rotation's gain also
takes the nominal mass and inertia the map's accelerations are computed with. What the
map misses beyond that is a constant world-frame acceleration (and angular
acceleration) per window of ``window`` seconds: the ``B`` and ``Beta`` above, one per
window, with ``P0, V0, Theta0, W0``. Each window's nuisance terms are projected out, so
they cost nothing to estimate. The excitation keeps station, so over a window the
unknown rest of the push hardly changes; pulses at four headings separate the
body-frame thrust from the world-frame push.

Estimation
----------
For fixed delays the model is linear in ``g, c, rho, q``; the delays enter through the
flow's edges, so Gauss-Newton with the edge derivatives (a ramp per edge) converges in a
few iterations. The wheel's rotor equation is a separate linear fit. The rotor inertia
``I_w`` (a datasheet figure) and the thruster mount points (marker frame) are taken from
the nominal platform: they set the scales, as the mass and stack inertia cannot be told
from the forces by motion alone. Then ``I = I_w / rho``, ``tau_i = I q_i`` and
``m = argmin sum_i (tau_i - m (p_i - c) x g_i)^2``.

Each pulse's own thrust error (valve repeatability) is a random effect: the last passes
are generalised least squares, its variance estimated by EM. Uncertainty: the
window-clustered (sandwich) covariance of the last linearised step, so residuals
correlated within a window (floor, noise) count as they are, propagated to the derived
quantities (mass, thrust, direction, torque) by ``bootstrap`` random draws.

Modules: :mod:`~flatfloor.identification.checks` (the log cleaned and checked),
:mod:`~flatfloor.identification.regressors` (flows, ramps, pulse responses),
:mod:`~flatfloor.identification.windows` (the nuisance projection),
:mod:`~flatfloor.identification.gls` (the weighted fits and their covariance),
:mod:`~flatfloor.identification.wheel` (the rotor); this one runs the Gauss-Newton loop
and derives the physical estimates.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import savgol_filter

from flatfloor.identification.checks import check_excitation, check_observable, clean_pose, commanded_pulses
from flatfloor.identification.data import IdentificationError, IdentLog
from flatfloor.identification.gls import joint_lsq, pulse_gls
from flatfloor.identification.regressors import Grid, cumtrapz2, pulse_responses, ramps
from flatfloor.identification.result import Identification, IdentifyConfig
from flatfloor.identification.rigid import rigid_body
from flatfloor.identification.wheel import wheel_fit
from flatfloor.identification.windows import Windows
from flatfloor.model.platform import Platform

__all__ = ["IdentifyConfig", "Identification", "identify", "check_excitation"]


def _project(win: Windows, win_r: Windows, m: np.ndarray) -> np.ndarray:
    """Columns x, y of ``m`` (samples, 3) projected in the translation's windows, the
    heading's column in the heading's."""
    if win_r is win:
        return win.project(m)
    out = np.empty_like(m)
    out[:, :2] = win.project(m[:, :2])
    out[:, 2:] = win_r.project(m[:, 2:])
    return out


def identify(log: IdentLog, nominal: Platform, floor=None, config: IdentifyConfig | None = None) -> Identification:
    """Estimate the platform from ``log`` (see the module notes); ``floor`` is the map
    the platform ran on (its push is subtracted), None for none."""
    config = config or IdentifyConfig()
    check_excitation(log, nominal, config)
    n = nominal.n_thrusters
    pose, valid = clean_pose(log, config.outlier_sigma)
    t = np.asarray(log.t, dtype=float)
    vidx = np.flatnonzero(valid)
    tv = t[vidx]
    # heading at every sample (interpolated over dropouts), smoothed for the rotation matrices
    th_all = np.interp(t, tv, pose[vidx, 2])
    th_s = savgol_filter(th_all, 11, 2) if th_all.size > 11 else th_all
    grid = Grid(float(t[0]), float(t[-1]), config.fine_dt, tv)
    th_mid = np.interp(grid.mid, t, th_s)
    cos_m, sin_m = np.cos(th_mid), np.sin(th_mid)
    pulses = commanded_pulses(log)
    # wheel angle phi = int omega at the valid samples
    if nominal.has_wheel:
        wt, ws = np.asarray(log.wheel_t, float), np.asarray(log.wheel_speed, float)
        ok = np.isfinite(ws)
        wt, ws = wt[ok], ws[ok]
        phi_w = np.concatenate([[0.0], np.cumsum(0.5 * (ws[1:] + ws[:-1]) * np.diff(wt))])
        phi = np.interp(tv, wt, phi_w)
        omega = np.interp(tv, wt, ws)
    else:
        phi = omega = np.zeros(tv.size)
    # the map's push (acceleration, angular acceleration), double-integrated
    floor_acc = np.zeros((3, tv.size))
    if floor is not None and not getattr(floor, "is_flat", True):
        cos_a, sin_a = np.cos(th_s[vidx]), np.sin(th_s[vidx])
        states = np.zeros((tv.size, 7))
        states[:, :3] = np.column_stack([pose[vidx, 0], pose[vidx, 1], th_s[vidx]])
        w = floor.wrench(states, nominal)
        # the map's moment is about the marker for a push through the nominal centre of
        # mass; the rotation needs the torque about the centre of mass, which is the same
        # wherever that centre is (on a plane the push acts through it): subtract R c x F
        cx, cy = nominal.center_of_mass
        rcx, rcy = cx * cos_a - cy * sin_a, cx * sin_a + cy * cos_a
        torque = w[:, 2] - (rcx * w[:, 1] - rcy * w[:, 0])
        floor_acc = cumtrapz2(tv, np.vstack([w[:, 0] / nominal.mass, w[:, 1] / nominal.mass, torque / nominal.inertia]))
    # the translation's windows may take a push changing within them (push_drift), the
    # heading's keep the floor torque's constant (their windows are the same, only the
    # nuisance polynomial differs)
    win = Windows(t, valid, config.window, 2 + config.floor_drift + config.push_drift, float(t[0]), config.cluster)
    win_r = Windows(t, valid, config.window, 2 + config.floor_drift, float(t[0]), config.cluster) \
        if config.push_drift else win
    px, py, th = pose[vidx, 0], pose[vidx, 1], pose[vidx, 2]
    cos_s, sin_s = np.cos(th_s[vidx]), np.sin(th_s[vidx])

    n_s = tv.size
    d_open = np.zeros(n)
    d_close = np.zeros(n)
    beta = 0.0
    # parameter layout: g (2n), c (2), rho, q (n), d_open (n), d_close (n), blowdown,
    # the map push's gain less one in translation and in rotation (kxy, kth), and rho
    # times the poses' latency behind the encoder (kappa)
    ig, ic, ir, iq, io, ix, ib = 0, 2 * n, 2 * n + 2, 2 * n + 3, 3 * n + 3, 4 * n + 3, 5 * n + 3
    ikx, ikt, il = ib + 1, ib + 2, ib + 3
    n_par = 5 * n + 7
    g = np.zeros((n, 2))
    q = np.zeros(n)
    thrust = nominal.thrust.copy()
    sig_p, sig_th = 1e-3, math.radians(0.1)
    pulse_var = 0.02**2
    # what does not change between iterations, projected once: data, CoM and wheel columns
    zxy = win.project(np.column_stack([px - floor_acc[0], py - floor_acc[1]]))
    zx = np.concatenate([zxy[:, 0], zxy[:, 1]])
    zt = win_r.project((th - floor_acc[2])[:, None])[:, 0]
    com_x = win.project(np.column_stack([-cos_s, sin_s]))
    com_y = win.project(np.column_stack([-sin_s, -cos_s]))
    phi_p = win_r.project(-phi[:, None])[:, 0]
    # the motion capture's latency: the heading a pose shows is the one of tau_m ago, the
    # encoder's wheel angle is now, so theta(t) + rho phi(t - tau_m) is the momentum:
    # rho phi(t) - kappa omega(t), kappa = rho tau_m (it biased I by -0.7 % at 10 ms)
    omega_p = win_r.project(omega[:, None])[:, 0]
    fl_xy = win.project(floor_acc[:2].T)  # the map push's columns (its gain less one)
    fl_x = np.concatenate([fl_xy[:, 0], fl_xy[:, 1]])
    fl_t = win_r.project(floor_acc[2][:, None])[:, 0]
    # a gain is fitted where the map's push shows in the poses: where its column alone
    # would give it to +-0.1 or better at the poses' noise (a map without torque, e.g. a
    # bowl, leaves kth out)
    mapped = config.floor_gain and floor is not None and not getattr(floor, "is_flat", True)
    fit_kx = mapped and float(np.linalg.norm(fl_x)) > 10.0 * sig_p
    fit_kt = mapped and float(np.linalg.norm(fl_t)) > 10.0 * sig_th
    kx_cols = np.r_[ikx:ikx + 1] if fit_kx else np.r_[0:0]
    kt_cols = np.r_[ikt:ikt + 1] if fit_kt else np.r_[0:0]
    cos_t, sin_t = np.cos(th_s), np.sin(th_s)
    history = []
    gls = 0  # generalised least-squares passes done (after plain Gauss-Newton converged)
    for it in range(config.iterations + 3):
        nonlinear = it > 0  # delays and blowdown from the second pass on (they need g and q)
        tcols = np.r_[ig:ir, io:ib + 1, kx_cols] if nonlinear else np.r_[ig:ir, kx_cols]
        rcols = np.r_[ir:io, io:ib + 1, kt_cols, il] if nonlinear else np.r_[ir:io, kt_cols, il]
        jx = np.empty((2 * n_s, tcols.size), order="F")
        jr = np.empty((n_s, rcols.size), order="F")
        flows = [grid.on_fraction(s + d_open[i], np.maximum(e + d_close[i], s + d_open[i]))
                 for i, (s, e) in enumerate(pulses)]
        # impulse spent so far (N s) and the thrust left (the tank blows down)
        fresh = np.concatenate([[0.0], np.cumsum(thrust @ np.array(flows)) * grid.dt])[:-1]
        # J' = F0 a (1 - beta J): what a blowing-down tank has spent, from the fresh-tank sum
        spent = -np.expm1(-beta * fresh) / beta if beta > 1e-12 else fresh
        left = 1.0 - beta * spent
        bx = np.zeros(grid.k)
        by = np.zeros(grid.k)
        bt = np.zeros(grid.k)
        for i, a in enumerate(flows):
            pr = _project(win, win_r, grid.double(np.vstack([a * left * cos_m, a * left * sin_m, a * left])).T)
            jx[:n_s, 2 * i], jx[:n_s, 2 * i + 1] = pr[:, 0], -pr[:, 1]
            jx[n_s:, 2 * i], jx[n_s:, 2 * i + 1] = pr[:, 1], pr[:, 0]
            jr[:, 1 + i] = pr[:, 2]
            if nonlinear:
                aj = a * spent
                bx -= aj * (g[i, 0] * cos_m - g[i, 1] * sin_m)
                by -= aj * (g[i, 0] * sin_m + g[i, 1] * cos_m)
                bt -= aj * q[i]
        jx[:n_s, ic:ir], jx[n_s:, ic:ir] = com_x, com_y
        jr[:, 0] = phi_p
        if fit_kx:
            jx[:, -1] = fl_x
        jr[:, -1] = omega_p
        if fit_kt:
            jr[:, -2] = fl_t
        nbx, nbt = -1 - int(fit_kx), -2 - int(fit_kt)  # the blowdown's columns
        if nonlinear:
            left_t = np.interp(t, grid.mid, left)
            for i, (s, e) in enumerate(pulses):
                for off, edges, sign in ((0, s + d_open[i], -1.0), (n, e + d_close[i], 1.0)):
                    ce, se = np.interp(edges, t, cos_t), np.interp(edges, t, sin_t)
                    f = sign * np.interp(edges, t, left_t)
                    wx = f * (g[i, 0] * ce - g[i, 1] * se)
                    wy = f * (g[i, 0] * se + g[i, 1] * ce)
                    r = _project(win, win_r, ramps(tv, edges, np.vstack([wx, wy, f * q[i]])).T)
                    col = ir + off + i  # position of the delay column in jx (after g, c)
                    jx[:n_s, col], jx[n_s:, col] = r[:, 0], r[:, 1]
                    jr[:, 1 + n + off + i] = r[:, 2]
            rb = _project(win, win_r, grid.double(np.vstack([bx, by, bt])).T)
            jx[:n_s, nbx], jx[n_s:, nbx], jr[:, nbt] = rb[:, 0], rb[:, 1], rb[:, 2]
        # model: z = J_lin p_lin + J_nl (d - d_cur); both blocks weighted by their noise
        blocks = [(jx / sig_p, zx / sig_p, tcols, 2), (jr / sig_th, zt / sig_th, rcols, 1)]
        if gls:
            resp = pulse_responses(pulses, d_open, d_close, g, q, t, cos_t, sin_t, np.interp(t, grid.mid, left), win,
                                   sig_p, sig_th, None if win_r is win else win_r)
            sol, cov, (res_x, res_t), pulse_var = pulse_gls(blocks, win, n_par, resp, pulse_var)
        else:
            sol, cov, (res_x, res_t) = joint_lsq(blocks, win, n_par)
        sig_p = float(np.sqrt(np.mean(res_x**2))) * sig_p or sig_p
        sig_th = float(np.sqrt(np.mean(res_t**2))) * sig_th or sig_th
        active = np.union1d(tcols, rcols)
        base = np.zeros(n_par)
        base[io:ix], base[ix:ib], base[ib] = d_open, d_close, beta
        p = base.copy()
        p[active] = sol[active] + (base[active] if nonlinear else 0.0)
        g = p[ig:ic].reshape(n, 2)
        q = p[iq:io]
        thrust = np.hypot(g[:, 0], g[:, 1]) * nominal.mass
        step = np.abs(np.concatenate([p[io:ib] - base[io:ib], [(p[ib] - beta) * 1e3]])).max() if nonlinear else np.inf
        if nonlinear:
            d_open, d_close, beta = p[io:ix].copy(), p[ix:ib].copy(), float(p[ib])
        history.append(step)
        if gls >= 2:
            break
        if gls or (it > 1 and step < 1e-5) or it >= config.iterations - 1:
            if not config.pulse_noise:
                break
            gls += 1  # the last passes weigh each pulse's own thrust error (random effects)
    cov = cov[np.ix_(active, active)]
    positions = np.array([th_.position for th_ in nominal.thrusters])
    rigid: dict[str, float] = {}
    if config.rigid_body:
        # each thruster's torque is its mount point's arm times its force: the heading
        # then measures the thrust too (a diagnostic: the data reject it beyond the
        # covariance, docs/identification.md, "The rigid-body constraint")
        p, cov, _mu, chi2 = rigid_body(p, cov, active, ig, ic, iq, positions)
        rigid = {"rigid_body_chi2": chi2, "rigid_body_dof": n - 1}
    # uncertainty: window-clustered (sandwich) covariance of the last linearised step,
    # propagated to the derived quantities by sampling
    rng = np.random.default_rng(config.seed)
    reps = []
    for draw in rng.multivariate_normal(np.zeros(active.size), cov, size=config.bootstrap, method="eigh"):
        pb = p.copy()
        pb[active] += draw
        reps.append(pb)
    reps_a = np.array(reps) if reps else p[None, :]

    pose_lag = float(p[il] / p[ir]) if nominal.has_wheel and p[ir] > 0 else 0.0
    wheel = wheel_fit(log, nominal, pose, valid, t, config, pose_lag) if nominal.has_wheel else None

    def derive(pv: np.ndarray, wheel_pv: np.ndarray | None) -> dict[str, np.ndarray]:
        gg = pv[ig:ic].reshape(n, 2)
        cc = pv[ic:ir]
        inertia = nominal.wheel.inertia / pv[ir] if nominal.has_wheel else float("nan")
        tq = inertia * pv[iq:io]
        arm = (positions[:, 0] - cc[0]) * gg[:, 1] - (positions[:, 1] - cc[1]) * gg[:, 0]
        mass = float(np.dot(tq, arm) / np.dot(arm, arm))
        return {"mass": np.array(mass), "inertia": np.array(inertia), "com": cc, "force": mass * gg, "torque": tq,
                "open": pv[io:ix], "close": pv[ix:ib], "blowdown": np.array(pv[ib]),
                "floor_gain_xy": np.array(1.0 + pv[ikx]), "floor_gain_rot": np.array(1.0 + pv[ikt]),
                "pose_lag": np.array(pv[il] / pv[ir] if pv[ir] > 0 else 0.0)}

    if not nominal.has_wheel:
        raise IdentificationError(f"platform {nominal.name}: no reaction wheel; the stack inertia and mass need the "
                                  "rotor as their reference (see docs/identification.md)")
    est = derive(p, None)
    boot = [derive(r, None) for r in reps_a]
    sigma: dict[str, np.ndarray | float] = {k: np.std(np.array([b[k] for b in boot]), axis=0) for k in est}
    thrust_b = np.array([np.hypot(b["force"][:, 0], b["force"][:, 1]) for b in boot])
    ang_b = np.array([np.arctan2(b["force"][:, 1], b["force"][:, 0]) for b in boot])
    sigma["thrust"] = np.std(thrust_b, axis=0)
    sigma["direction_rad"] = np.std(np.unwrap(ang_b, axis=0), axis=0)
    gain = visc = coul = None
    motor_delay = 0.0
    if wheel is not None:
        (gain, visc, coul, motor_delay, _lag), wsig, wres = wheel
        sigma.update(torque_gain=wsig[0], viscous_friction=wsig[1], coulomb_friction=wsig[2])
    out = Identification(
        mass=float(est["mass"]), inertia=float(est["inertia"]), center_of_mass=np.asarray(est["com"]),
        force=np.asarray(est["force"]), torque=np.asarray(est["torque"]), open_delay=np.asarray(est["open"]),
        close_delay=np.asarray(est["close"]), blowdown=float(est["blowdown"]), torque_gain=gain, viscous_friction=visc, coulomb_friction=coul,
        sigma=sigma,
        residual_rms={"position_m": sig_p, "heading_rad": sig_th, **({"rotor_rad": wheel[2]} if wheel else {})},
        info={"iterations": len(history), "pulse_noise": math.sqrt(pulse_var), "motor_delay_s": motor_delay, "windows": int(win.n_windows), "samples": int(n_s),
              "dropped_samples": int(t.size - n_s), "duration_s": float(t[-1] - t[0]),
              "pose_lag_s": pose_lag, **rigid,
              **({"floor_gain_xy": 1.0 + float(p[ikx])} if fit_kx else {}),
              **({"floor_gain_rot": 1.0 + float(p[ikt])} if fit_kt else {})},
    )
    check_observable(out, nominal, log.source)
    return out
