#!/usr/bin/python3
"""peer.py DIR [--quick] - the same computations as `mountlab bench`, written
the way a competent numpy/scipy user would, on identical inputs.

Prints "key value" lines: figures with the same names as mountlab's
(frf_ns_per_point, sim_nonlinear_rtf, sine_fit_us, ...) and check_N outputs
that mountlab compares with its own to show the work was equal.
Run by `mountlab bench` under Debian's /usr/bin/python3 (python3-scipy).
"""
import math
import os
import sys
import time

import numpy as np
import scipy.integrate
import scipy.optimize
import scipy.signal

KG = 1e-3
P = dict(K_r=180.0, B_r=0.19, A_r=3650.0, C1=2.39e5, C2=2.03e7, I_i=3.2e-10, R_i=2.9e-8,
         A_s=2897.0, m_s=0.261 * KG, k_s=5.9, b_s=0.03, G_s=6.4, M_e=100 * KG)


def median_time(fn, reps):
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    ts.sort()
    return ts[len(ts) // 2]


def emit(key, value):
    print(f"{key} {value:.17g}")


# --- frequency response: eq. 2.13 vectorised, and scipy.signal.freqresp ----
def frf(quick):
    n = 2000 if quick else 10000
    f = np.logspace(-1, 3, n)
    p = P
    s = 2j * np.pi * f

    def numpy_eq213():
        d = p["I_i"] * s**2 + p["R_i"] * s + 1 / p["C1"] + 1 / p["C2"]
        return p["K_r"] + p["B_r"] * s + p["A_r"]**2 / p["C1"] * (p["I_i"] * s**2 + p["R_i"] * s + 1 / p["C2"]) / d

    reps = 20 if quick else 50
    t = median_time(numpy_eq213, reps)
    k = numpy_eq213()
    emit("frf_ns_per_point", t / n * 1e9)
    emit("check_0", float(np.sum(k.real)))
    # The same model as a state space for freqresp: the hydraulic part with
    # states p1, p2, q driven by the displacement's velocity (eq. 2.1, 2.2,
    # 2.6), F_T = K_r x + B_r v - A_r p1; freqresp gives the part per unit
    # velocity, times j*w per unit displacement.
    A = np.array([[0, 0, -1 / p["C1"]], [0, 0, 1 / p["C2"]], [1 / p["I_i"], -1 / p["I_i"], -p["R_i"] / p["I_i"]]])
    B = np.array([[-p["A_r"] / p["C1"]], [0], [0]])
    C = np.array([[-p["A_r"], 0, 0]])
    D = np.array([[0.0]])
    sys_ss = scipy.signal.StateSpace(A, B, C, D)
    w = 2 * np.pi * f

    def freqresp():
        _, h = scipy.signal.freqresp(sys_ss, w)
        return p["K_r"] + 1j * w * p["B_r"] + h * 1j * w

    t2 = median_time(freqresp, 3 if quick else 5)
    emit("frf_freqresp_ns_per_point", t2 / n * 1e9)


# --- nonlinear simulation: solve_ivp on the same equations ----------------
def sim_rhs(t, z, p, om, osc, tau_e, r_q, kappa, bias):
    p1, p2, q, xs, vs, F = z
    u = osc * math.sin(om * t)
    fm = -kappa * (2 * bias * u + u * u)
    dF = (fm - F) / tau_e
    acc = (F - p["A_s"] * p1 - p["k_s"] * xs - p["b_s"] * vs) / p["m_s"]
    return [(p["A_s"] * vs - q) / p["C1"], q / p["C2"],
            (p1 - p2 - (p["R_i"] + r_q * abs(q)) * q) / p["I_i"], vs, acc, dF]


def sim_force(z, p):
    p1, p2, q, xs, vs, F = z
    return -p["A_r"] * p1 + p["k_s"] * xs + p["b_s"] * vs - F


def sim_nonlinear(quick):
    p = P
    om, osc, tau_e, r_q, kappa, bias = 2 * math.pi * 40, 0.4, 0.0015, 1e-12, 3.2, 1.0
    secs = 0.1 if quick else 0.5
    t_eval = np.arange(1, int(round(secs * 1e4)) + 1) * 1e-4
    t0 = time.perf_counter()
    sol = scipy.integrate.solve_ivp(sim_rhs, (0, secs), np.zeros(6), method="RK45", t_eval=t_eval,
                                    args=(p, om, osc, tau_e, r_q, kappa, bias), rtol=1e-8, atol=1e-12)
    dt = time.perf_counter() - t0
    emit("sim_nonlinear_rtf", secs / dt)
    # from rest, F_T at t = 0.05 s (sensor_delay off for the check)
    i = int(round(0.05 * 1e4)) - 1
    emit("check_2", float(sim_force(sol.y[:, i], p)))


# --- sine fit: least squares with numpy ------------------------------------
def sine_fit(d, quick):
    data = np.loadtxt(os.path.join(d, "sine.txt"))
    t, y = data[:, 0], data[:, 1]
    w = 2 * np.pi * 23.7

    def fit():
        cols = [np.ones_like(t)]
        for h in range(1, 6):
            cols += [np.sin(h * w * t), np.cos(h * w * t)]
        a = np.column_stack(cols)
        c, *_ = np.linalg.lstsq(a, y, rcond=None)
        return c

    reps = 200 if quick else 2000
    tm = median_time(fit, 5) if quick else None
    t0 = time.perf_counter()
    for _ in range(reps):
        c = fit()
    tm = (time.perf_counter() - t0) / reps
    emit("sine_fit_us", tm * 1e6)
    emit("check_1", float(math.hypot(c[1], c[2])))


# --- linear simulation: scipy.signal.lsim on the 7-state engine model -------
def engine_model(p):
    """x' = A x + B u with x = (x_e, v_e, p1, p2, x_s, v_s, q), u = (F_e, i - i_bias);
    y = F_T.  Written from physics.md's equations (as mountlab's ss.c)."""
    Me, ms = p["M_e"], p["m_s"]
    A = np.zeros((7, 7))
    A[0, 1] = 1
    A[1, :] = [-p["K_r"] / Me, -p["B_r"] / Me, p["A_r"] / Me, 0, 0, 0, 0]
    A[2, :] = [0, -p["A_r"] / p["C1"], 0, 0, 0, p["A_s"] / p["C1"], -1 / p["C1"]]
    A[3, 6] = 1 / p["C2"]
    A[4, 5] = 1
    A[5, :] = [0, 0, -p["A_s"] / ms, 0, -p["k_s"] / ms, -p["b_s"] / ms, 0]
    A[6, :] = [0, 0, 1 / p["I_i"], -1 / p["I_i"], 0, 0, -p["R_i"] / p["I_i"]]
    B = np.zeros((7, 2))
    B[1, 0] = 1 / Me
    B[5, 1] = -p["G_s"] / ms
    C = np.array([[p["K_r"], p["B_r"], -p["A_r"], 0, p["k_s"], p["b_s"], 0]])
    D = np.array([[0.0, p["G_s"]]])
    return A, B, C, D


def sim_linear(quick):
    secs = 0.5 if quick else 2.0
    n = int(round(secs * 1e4))
    t = np.arange(n) * 1e-4
    u = np.column_stack([50 * np.sin(2 * np.pi * 20 * t), 0.3 * np.sin(2 * np.pi * 40 * t)])
    sysl = scipy.signal.StateSpace(*engine_model(P))
    t0 = time.perf_counter()
    _, y, _ = scipy.signal.lsim(sysl, u, t, interp=False)
    dt = time.perf_counter() - t0
    emit("sim_linear_rtf", secs / dt)
    emit("check_3", float(y[-1]))


# --- identification: scipy.optimize.least_squares on the same points -------
def eq423(p, s):
    d = p["I_i"] * p["C2"] * s**2 + p["R_i"] * p["C2"] * s + 1
    psi = d / (p["C2"] + p["C1"] * d)
    dp = p["m_s"] * s**2 + p["b_s"] * s + p["k_s"] + p["A_s"]**2 * psi
    ar, a_s = p["A_r"], p["A_s"]
    return (p["K_r"] + p["B_r"] * s + ar**2 * psi
            + ((p["k_s"] + p["b_s"] * s) * (a_s * ar * psi) - a_s**2 * ar**2 * psi**2) / dp)


def identify(d, quick):
    with open(os.path.join(d, "identify.txt")) as fh:
        names = fh.readline().split()[1:]
        start = dict(kv.split("=") for kv in fh.readline().split()[1:])
        start = {k: float(v) for k, v in start.items()}
        pts = np.loadtxt(fh)
    f, h, se = pts[:, 0], pts[:, 1] + 1j * pts[:, 2], pts[:, 3]
    s = 2j * np.pi * f

    def resid(x):
        p = dict(start)
        for k, v in zip(names, x):
            p[k] = math.exp(v)
        r = (eq423(p, s) - h) / se
        return np.concatenate([r.real, r.imag])

    x0 = np.log([start[k] for k in names])
    reps = 3 if quick else 10
    # both of least_squares' methods for an unbounded problem: trf (the
    # default) and lm (MINPACK's Levenberg-Marquardt, about 3x faster here);
    # identify_ms is the faster of the two, the figure mountlab must beat
    best, sol = math.inf, None
    for method in ("trf", "lm"):
        t0 = time.perf_counter()
        for _ in range(reps):
            res = scipy.optimize.least_squares(resid, x0, method=method, x_scale="jac")
        dt = (time.perf_counter() - t0) / reps
        emit(f"identify_{method}_ms", dt * 1e3)
        if dt < best:
            best, sol = dt, res
    emit("identify_ms", best * 1e3)
    if "K_r" in names:
        emit("check_4", math.exp(sol.x[names.index("K_r")]))


# --- the time-domain predictor: a written cubic rubber, settled by solve_ivp -------
STEADY_F = [5, 10, 20, 40]


def steady_rhs(t, z, p, om, X, k3):
    p1, p2, q, xs, vs = z
    ve = X * om * math.cos(om * t)
    return [(-p["A_r"] * ve + p["A_s"] * vs - q) / p["C1"], q / p["C2"],
            (p1 - p2 - p["R_i"] * q) / p["I_i"], vs,
            (-p["A_s"] * p1 - p["k_s"] * xs - p["b_s"] * vs) / p["m_s"]]


def steady(quick):
    """Per step: the mount with a hardening rubber (K_r x + k3 x^3) driven at
    0.25 mm, integrated from rest until its slowest mode (the compensation
    chamber) has settled to 1e-5, then one period analysed: what a scipy user
    does for a periodic steady state."""
    p, X, k3 = P, 0.25, 6.0
    fs = STEADY_F[:2] if quick else STEADY_F
    t0 = time.perf_counter()
    for k, f in enumerate(fs):
        om = 2 * math.pi * f
        T = 1 / f
        settle = math.ceil(6.0 / T) * T
        n = 256
        t_eval = settle + np.arange(n) * T / n
        sol = scipy.integrate.solve_ivp(steady_rhs, (0, settle + T), np.zeros(5), method="RK45", t_eval=t_eval,
                                        args=(p, om, X, k3), rtol=1e-9, atol=1e-14)
        p1, p2, q, xs, vs = sol.y
        th = om * (t_eval - settle)
        xe = X * np.sin(th)
        ve = X * om * np.cos(th)
        ft = p["K_r"] * xe + p["B_r"] * ve + k3 * xe ** 3 - p["A_r"] * p1 + p["k_s"] * xs + p["b_s"] * vs
        F1 = 2 / n * np.sum(ft * (np.sin(th) + 1j * np.cos(th)))
        if k == 1:
            emit("check_7", float(abs(F1) / X))
    emit("steady_step_ms", (time.perf_counter() - t0) / len(fs) * 1e3)


def main():
    if len(sys.argv) < 2:
        sys.exit("usage: peer.py DIR [--quick]")
    d = sys.argv[1]
    quick = "--quick" in sys.argv[2:]
    frf(quick)
    sine_fit(d, quick)
    sim_nonlinear(quick)
    sim_linear(quick)
    identify(d, quick)
    steady(quick)
    extra = os.path.join(os.path.dirname(os.path.abspath(__file__)), "peer_more.py")
    if os.path.exists(extra):
        import importlib.util
        spec = importlib.util.spec_from_file_location("peer_more", extra)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        mod.run(d, quick, emit, P)


if __name__ == "__main__":
    main()
