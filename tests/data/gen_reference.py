#!/usr/bin/env python3
"""Generate the scipy reference vectors for cornerplan's tests.

Run from the repository root (or anywhere):
    pip install numpy scipy
    python3 tests/data/gen_reference.py

Writes, next to this script:
    butterworth.json, zvd.json, deviation_integrals.json, plant_foh.json

Everything below is computed from first principles (scipy.signal designs,
numerical ODE integration, matrix exponentials, quadrature); the project's
closed forms are NOT reused, so these vectors can catch mistakes in them.
The only place the ZVD formula appears is the shaper definition itself
(amplitudes and times), which is the input, not a result.
"""

import json
import math
import os
import platform
import sys

import numpy as np
import scipy
import scipy.integrate
import scipy.linalg
import scipy.signal

HERE = os.path.dirname(os.path.abspath(__file__))

GENERATED_BY = {
    "script": "tests/data/gen_reference.py",
    "python": platform.python_version(),
    "numpy": np.__version__,
    "scipy": scipy.__version__,
}

AXES = {
    "X": {"f0_hz": 23.9, "zeta": 0.0641},
    "Y": {"f0_hz": 39.74, "zeta": 0.081},
}


def fl(a):
    """numpy -> plain python floats (nested lists), full precision on dump."""
    return np.asarray(a, dtype=float).tolist()


def dump(name, obj, compact=False):
    path = os.path.join(HERE, name)
    with open(path, "w") as f:
        if compact:  # large arrays: no indentation, to stay well under 200 KB
            json.dump(obj, f, separators=(",", ":"), allow_nan=False)
        else:
            json.dump(obj, f, indent=1, allow_nan=False)
        f.write("\n")
    size = os.path.getsize(path)
    print(f"wrote {path} ({size / 1024:.1f} KB)")
    assert size < 200 * 1024, f"{name} is too large"


def rel(a, b):
    return abs(a - b) / max(abs(b), 1e-300)


# ---------------------------------------------------------------------------
# 1. Butterworth
# ---------------------------------------------------------------------------
def gen_butterworth():
    print("\n== butterworth ==")
    designs = [(4, 4.78, 1000), (4, 7.948, 1000), (2, 10, 1000), (3, 4.78, 1000),
               (5, 50, 2000), (4, 4.78, 500), (6, 1.0, 1000)]
    filters = []
    for n, fc, fs in designs:
        sos = scipy.signal.butter(n, fc, fs=fs, output="sos")
        filters.append({"order": n, "fc_hz": float(fc), "fs_hz": float(fs),
                        "sos": fl(sos)})

    # Check against DESIGN.md's printed coefficients.
    design_ref = {
        4.78: [[4.89101327142090970e-08, 9.78202654284181939e-08, 4.89101327142090970e-08,
                1, -1.94513365967571095, 0.946011262957073162],
               [1, 2, 1, 1, -1.97638612494944721, 0.977277828683978167]],
        7.948: [[3.64461492739459215e-07, 7.28922985478918431e-07, 3.64461492739459215e-07,
                 1, -1.90944636944799062, 0.911829810573524080],
                [1, 2, 1, 1, -1.96006394390997807, 0.962510567752019264]],
    }
    for fc, ref in design_ref.items():
        sos = scipy.signal.butter(4, fc, fs=1000, output="sos")
        worst = max(rel(sos[i][j], ref[i][j]) if ref[i][j] != 0 else abs(sos[i][j])
                    for i in range(2) for j in range(6))
        print(f"  butter(4, {fc}, fs=1000) vs DESIGN.md: max rel diff {worst:.3e}")
        assert worst < 1e-9

    # Zero-phase filtering vector, zero padding, zero initial state.
    n_x = 400
    pad = 3000
    k = np.arange(n_x, dtype=float)
    x = (2.0 * np.exp(-((k - 60.0) / 12.0) ** 2)
         - 1.5 * np.exp(-((k - 150.0) / 25.0) ** 2)
         + 0.75 * np.sin(np.pi * (k - 200.0) / 40.0) ** 2 * ((k >= 200) & (k < 240))
         + 1.0 * (k >= 300))
    xp = np.concatenate([np.zeros(pad), x, np.zeros(pad)])
    sos = scipy.signal.butter(4, 4.78, fs=1000, output="sos")
    fwd = scipy.signal.sosfilt(sos, xp)           # zero initial state
    y = scipy.signal.sosfilt(sos, fwd[::-1])[::-1]  # zero initial state, backward
    print(f"  zero-phase: |y| at ends {abs(y[0]):.3e} {abs(y[-1]):.3e}, max {y.max():.6f}")

    dump("butterworth.json", {
        "generated_by": GENERATED_BY,
        "description": ("scipy.signal.butter(order, fc_hz, fs=fs_hz, output='sos'); each "
                        "section is [b0, b1, b2, a0, a1, a2]. 'zero_phase' filters the "
                        "padded signal forward then backward with scipy.signal.sosfilt, "
                        "zero initial state both ways."),
        "filters": filters,
        "zero_phase": {
            "filter": {"order": 4, "fc_hz": 4.78, "fs_hz": 1000.0, "sos": fl(sos)},
            "x_description": (
                "x[k], k = 0..399: 2*exp(-((k-60)/12)^2) - 1.5*exp(-((k-150)/25)^2)"
                " + 0.75*sin(pi*(k-200)/40)^2 for 200 <= k < 240 (else 0)"
                " + 1.0 for k >= 300 (a step, back to 0 in the padding after k = 399)"),
            "x": fl(x),
            "pad": pad,
            "padded_length": int(xp.size),
            "procedure": ("xp = [0]*pad + x + [0]*pad; f = sosfilt(sos, xp); "
                          "y = reverse(sosfilt(sos, reverse(f))); x[k] sits at "
                          "y[pad + k]"),
            "y": fl(y),
        },
    }, compact=True)


# ---------------------------------------------------------------------------
# 2. ZVD shapers
# ---------------------------------------------------------------------------
def zvd(f0, zeta):
    w0 = 2 * math.pi * f0
    wd = w0 * math.sqrt(1 - zeta ** 2)
    K = math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2))
    Td = 2 * math.pi / wd
    A = np.array([1.0, 2 * K, K * K]) / (1 + K) ** 2
    t = np.array([0.0, Td / 2, Td])
    return {"omega0": w0, "omega_d": wd, "K": K, "Td": Td, "A": A, "t": t}


def convolve_shapers(A1, t1, A2, t2, tol=1e-12):
    pairs = sorted((ta + tb, aa * ab) for aa, ta in zip(A1, t1) for ab, tb in zip(A2, t2))
    times, amps = [], []
    for t, a in pairs:
        if times and abs(t - times[-1]) <= tol:
            amps[-1] += a
        else:
            times.append(t)
            amps.append(a)
    return np.array(amps), np.array(times)


def plant_matrices(w0, zeta):
    """x = [position, velocity], input u = position command."""
    A = np.array([[0.0, 1.0], [-w0 * w0, -2 * zeta * w0]])
    B = np.array([[0.0], [w0 * w0]])
    return A, B


def residual_amplitude_numeric(A_imp, t_imp, w, zeta):
    """Simulate the plant w^2/(s^2+2 zeta w s+w^2) hit by the impulse train
    (each impulse of area a adds a*w^2 to the velocity), propagating exactly
    with the matrix exponential; return the free-vibration amplitude just
    after the last impulse, and the same for one unit impulse applied at the
    last impulse time (the Singer-Seering reference)."""
    Ac, Bc = plant_matrices(w, zeta)
    wd = w * math.sqrt(1 - zeta ** 2)
    x = np.zeros(2)
    tprev = 0.0
    for a, ti in zip(A_imp, t_imp):
        x = scipy.linalg.expm(Ac * (ti - tprev)) @ x
        x = x + a * Bc[:, 0]
        tprev = ti
    # amplitude of y = e^{-zeta w t}(c1 cos wd t + c2 sin wd t) at this instant
    def amp(s):
        y, v = s
        return math.hypot(y, (v + zeta * w * y) / wd)
    ref = amp(Bc[:, 0] * 1.0)
    return amp(x), ref


def singer_seering_V(A_imp, t_imp, w, zeta):
    wd = w * math.sqrt(1 - zeta ** 2)
    e = np.exp(zeta * w * t_imp)
    C = np.sum(A_imp * e * np.cos(wd * t_imp))
    S = np.sum(A_imp * e * np.sin(wd * t_imp))
    return math.exp(-zeta * w * t_imp[-1]) * math.hypot(C, S)


def gen_zvd():
    print("\n== zvd ==")
    ratios = [0.8, 0.9, 1.0, 1.1, 1.2]
    out_axes = {}
    shapers = {}
    design_ref = {
        "X": ([0.302805083, 0.494944390, 0.202250526], [0, 0.0209636142, 0.0419272284], 0.0188556),
        "Y": ([0.317512558, 0.491939938, 0.190547504], [0, 0.0126232603, 0.0252465207], 0.0110205),
    }
    for name, p in AXES.items():
        z = zvd(p["f0_hz"], p["zeta"])
        shapers[name] = z
        A, t = z["A"], z["t"]
        mean_delay = float(np.sum(A * t))
        res, ref = residual_amplitude_numeric(A, t, z["omega0"], p["zeta"])
        res_pct = 100 * res / ref
        Vs = []
        for r in ratios:
            w = r * z["omega0"]
            num, numref = residual_amplitude_numeric(A, t, w, p["zeta"])
            Vf = singer_seering_V(A, t, w, p["zeta"])
            Vs.append({"ratio": r, "f_hz": r * p["f0_hz"],
                       "V_percent": 100 * Vf,
                       "V_percent_numeric": 100 * num / numref})
            assert abs(100 * Vf - 100 * num / numref) < 1e-9
        rA, rt, rtau = design_ref[name]
        print(f"  {name}: A={A.tolist()} t={t.tolist()} tau={mean_delay:.10g}")
        print(f"     vs DESIGN.md: max|dA|={max(abs(a - b) for a, b in zip(A, rA)):.2e} "
              f"max|dt|={max(abs(a - b) for a, b in zip(t, rt)):.2e} "
              f"dtau={mean_delay - rtau:.2e}")
        print(f"     residual at f0 (numeric): {res_pct:.3e} %; V%: "
              + ", ".join(f"{v['ratio']}:{v['V_percent']:.4f}" for v in Vs))
        out_axes[name] = {
            "f0_hz": p["f0_hz"], "zeta": p["zeta"],
            "omega0": z["omega0"], "omega_d": z["omega_d"], "K": z["K"], "Td": z["Td"],
            "A": fl(A), "t": fl(t), "A_sum": float(np.sum(A)),
            "mean_delay": mean_delay,
            "variance": float(np.sum(A * t * t) - mean_delay ** 2),
            "residual_at_f0_percent_numeric": res_pct,
            "residual_vibration": Vs,
        }

    X, Y = shapers["X"], shapers["Y"]
    Ac, tc = convolve_shapers(X["A"], X["t"], Y["A"], Y["t"])
    common_delay = float(np.sum(Ac * tc))
    print(f"  common: {len(Ac)} impulses, mean delay {common_delay * 1e3:.6f} ms "
          f"(DESIGN.md: 29.88 ms), sum A = {np.sum(Ac):.17g}")
    common_res = {}
    for name, p in AXES.items():
        w0 = shapers[name]["omega0"]
        res, ref = residual_amplitude_numeric(Ac, tc, w0, p["zeta"])
        Vs = []
        for r in ratios:
            w = r * w0
            num, numref = residual_amplitude_numeric(Ac, tc, w, p["zeta"])
            Vs.append({"ratio": r, "f_hz": r * p["f0_hz"],
                       "V_percent": 100 * singer_seering_V(Ac, tc, w, p["zeta"]),
                       "V_percent_numeric": 100 * num / numref})
        common_res[name] = {"residual_at_f0_percent_numeric": 100 * res / ref,
                            "residual_vibration": Vs}
        print(f"     common on {name}: residual at f0 {100 * res / ref:.3e} %")

    dump("zvd.json", {
        "generated_by": GENERATED_BY,
        "description": (
            "ZVD shapers: omega0 = 2 pi f0, omega_d = omega0 sqrt(1-zeta^2), "
            "K = exp(-zeta pi / sqrt(1-zeta^2)), Td = 2 pi / omega_d, "
            "A = [1, 2K, K^2]/(1+K)^2, t = [0, Td/2, Td]. mean_delay = sum A_i t_i, "
            "variance = sum A_i t_i^2 - mean_delay^2. residual_at_f0_percent_numeric: "
            "the shaped impulse train simulated on the plant omega0^2/(s^2+2 zeta omega0 s"
            "+omega0^2) (exact matrix-exponential propagation), free-vibration amplitude "
            "after the last impulse over that of one unit impulse at the last impulse "
            "time, in %. residual_vibration: Singer-Seering V(w, zeta) = "
            "exp(-zeta w t_N) sqrt((sum A_i exp(zeta w t_i) cos(w_d t_i))^2 + "
            "(sum A_i exp(zeta w t_i) sin(w_d t_i))^2), w_d = w sqrt(1-zeta^2), "
            "at w = ratio * omega0 with the design zeta, in % (V_percent, from the sum) "
            "and the same ratio from simulation (V_percent_numeric)."),
        "axes": out_axes,
        "common": {
            "description": ("X (x) Y: convolution of the two ZVD shapers, impulses "
                            "sorted by time, equal times (within 1e-12 s) merged "
                            "(none are equal here)."),
            "n_impulses": int(len(Ac)),
            "A": fl(Ac), "t": fl(tc), "A_sum": float(np.sum(Ac)),
            "mean_delay": common_delay,
            "variance": float(np.sum(Ac * tc * tc) - common_delay ** 2),
            "t_last": float(tc[-1]),
            "on_axis": common_res,
        },
    })
    return shapers, (Ac, tc)


# ---------------------------------------------------------------------------
# 3. Deviation integrals
# ---------------------------------------------------------------------------
def shaped_input(kind, A_imp, t_imp):
    if kind == "step":
        return lambda t: float(np.sum(A_imp[t_imp <= t]))
    return lambda t: float(np.sum(A_imp * np.maximum(t - t_imp, 0.0)))


def reference_input(kind):
    return (lambda t: 1.0) if kind == "step" else (lambda t: t)


def integrals_ivp(kind, A_imp, t_imp, w0, zeta, windows):
    """Augmented ODE [y, v, J], J' = ref(t) - y, integrated with DOP853 piecewise
    between the impulse times (so the input is smooth in every piece), rtol 1e-12."""
    u_of = shaped_input(kind, A_imp, t_imp)
    r_of = reference_input(kind)
    breaks = sorted(set([0.0] + [float(t) for t in t_imp] + list(windows)))
    state = np.zeros(3)
    out = {}
    for a, b in zip(breaks[:-1], breaks[1:]):
        if b <= a:
            continue
        mid = 0.5 * (a + b)
        # the input is affine on (a, b): u(t) = u0 + u1 (t - mid)
        u0 = u_of(mid)
        u1 = 0.0 if kind == "step" else float(np.sum(A_imp[t_imp < mid]))

        def rhs(t, s):
            y, v, _ = s
            u = u0 + u1 * (t - mid)
            return [v, w0 * w0 * (u - y) - 2 * zeta * w0 * v, r_of(t) - y]

        sol = scipy.integrate.solve_ivp(rhs, (a, b), state, method="DOP853",
                                        rtol=1e-12, atol=1e-16)
        assert sol.success
        state = sol.y[:, -1]
        for wv in windows:
            if wv == b:
                out[wv] = float(state[2])
    return [out[wv] for wv in windows]


def integrals_lsim(kind, A_imp, t_imp, w0, zeta, windows, dt_max=1e-6):
    """Cross-check: scipy.signal.lsim run segment by segment between the impulse
    times and window ends (each segment on its own uniform grid, dt <= dt_max,
    state carried over, so every kink of the input sits on a grid point and the
    FOH propagation is exact), then composite Simpson quadrature per segment."""
    Ac, Bc = plant_matrices(w0, zeta)
    sys_ = (Ac, Bc, np.eye(2), np.zeros((2, 1)))
    u_of = shaped_input(kind, A_imp, t_imp)
    r_of = reference_input(kind)
    breaks = sorted(set([0.0] + [float(t) for t in t_imp] + list(windows)))
    x0 = np.zeros(2)
    acc = 0.0
    out = {}
    for a, b in zip(breaks[:-1], breaks[1:]):
        n = int(math.ceil((b - a) / dt_max))
        n += n % 2  # even number of intervals for Simpson
        tt = np.linspace(a, b, n + 1)
        mid = 0.5 * (a + b)
        if kind == "step":
            uu = np.full_like(tt, u_of(mid))
        else:
            slope = float(np.sum(A_imp[t_imp < mid]))
            uu = u_of(mid) + slope * (tt - mid)
        _, yy, xx = scipy.signal.lsim(sys_, uu, tt - a, X0=x0)
        ref = np.ones_like(tt) if kind == "step" else tt
        acc += scipy.integrate.simpson(ref - yy[:, 0], x=tt)
        x0 = xx[-1]
        for wv in windows:
            if wv == b:
                out[wv] = acc
    return [out[wv] for wv in windows]


def gen_deviation(shapers, common):
    print("\n== deviation integrals ==")
    factors = [0.25, 0.5, 1.0, 1.5, 2.0, 4.0]
    design_ref = {
        ("X", "own"): (0.0197093, 0.000567352),
        ("Y", "own"): (0.0116693, 0.000203158),
        ("X", "common"): (0.0307299, 0.00148811),
        ("Y", "common"): (0.0305250, 0.00145247),
    }
    cases = []
    worst = 0.0
    table = []
    for shaper_kind in ("own", "common"):
        for name, p in AXES.items():
            w0 = 2 * math.pi * p["f0_hz"]
            if shaper_kind == "own":
                A_imp, t_imp = shapers[name]["A"], shapers[name]["t"]
            else:
                A_imp, t_imp = common
            t_last = float(t_imp[-1])
            windows = [f * t_last for f in factors]
            res = {}
            errs = {}
            for kind in ("step", "ramp"):
                a = integrals_ivp(kind, A_imp, t_imp, w0, p["zeta"], windows)
                b = integrals_lsim(kind, A_imp, t_imp, w0, p["zeta"], windows)
                res[kind] = a
                errs[kind] = max(abs(x - y) for x, y in zip(a, b))
                worst = max(worst, errs[kind])
            i1 = factors.index(1.0)
            rs, rr = design_ref[(name, shaper_kind)]
            table.append((name, shaper_kind, res["step"][i1], rs, res["ramp"][i1], rr))
            cases.append({
                "axis": name, "shaper": shaper_kind,
                "f0_hz": p["f0_hz"], "zeta": p["zeta"],
                "shaper_A": fl(A_imp), "shaper_t": fl(t_imp), "t_last": t_last,
                "window_factors": factors, "w": windows,
                "I_s": res["step"], "I_r": res["ramp"],
                "abs_error_estimate": {"I_s": errs["step"], "I_r": errs["ramp"]},
            })
    print(f"  {'case':10s} {'I_s (here)':>20s} {'DESIGN.md':>12s} {'diff':>10s} "
          f"{'I_r (here)':>22s} {'DESIGN.md':>12s} {'diff':>10s}")
    for name, sk, s, rs, r, rr in table:
        print(f"  {name + ' ' + sk:10s} {s:20.15g} {rs:12.7g} {s - rs:10.2e} "
              f"{r:22.15g} {rr:12.6g} {r - rr:10.2e}")
    print(f"  max |solve_ivp - lsim/Simpson| over all values: {worst:.2e}")

    dump("deviation_integrals.json", {
        "generated_by": GENERATED_BY,
        "description": (
            "I_s(w) = int_0^w (1 - s~(t)) dt [s], I_r(w) = int_0^w (t - r~(t)) dt [s^2], "
            "s~, r~ = responses of the unity-gain plant omega0^2/(s^2+2 zeta omega0 s+"
            "omega0^2) (omega0 = 2 pi f0), at rest at t = 0, to the shaped unit step "
            "sum A_i H(t - t_i) and the shaped unit ramp sum A_i (t - t_i)_+. "
            "shaper 'own' = the axis's ZVD, 'common' = the X (x) Y convolution. "
            "w = window_factors * t_last. Values: solve_ivp DOP853 (rtol 1e-12, "
            "atol 1e-16) on the augmented state [y, y', J] piecewise between impulse "
            "times. abs_error_estimate: max |difference| over the windows against an "
            "independent scipy.signal.lsim run (segment-wise exact FOH, dt <= 1e-6 s) "
            "integrated with composite Simpson."),
        "cases": cases,
        "abs_error_estimate_max": worst,
    })


# ---------------------------------------------------------------------------
# 4. Exact FOH discretization of the plant
# ---------------------------------------------------------------------------
def foh_matrices(w0, zeta, T):
    Ac, Bc = plant_matrices(w0, zeta)
    # augmented state [x (2), u, du/dt], du/dt constant over a sample
    M = np.zeros((4, 4))
    M[:2, :2] = Ac
    M[:2, 2:3] = Bc
    M[2, 3] = 1.0
    E = scipy.linalg.expm(M * T)
    Phi = E[:2, :2]
    G_u = E[:2, 2]       # weight of u_n
    G_du = E[:2, 3]      # weight of the slope (u_{n+1} - u_n)/T
    Gamma1 = G_du / T
    Gamma0 = G_u - Gamma1
    return Phi, Gamma0, Gamma1


def gen_plant_foh():
    print("\n== plant FOH ==")
    T = 0.001
    out_axes = {}
    mats = {}
    for name, p in AXES.items():
        w0 = 2 * math.pi * p["f0_hz"]
        zeta = p["zeta"]
        Phi, G0, G1 = foh_matrices(w0, zeta, T)
        Ac, Bc = plant_matrices(w0, zeta)
        Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete(
            (Ac, Bc, np.eye(2), np.zeros((2, 1))), T, method="foh")
        # scipy's foh state is xi = x - Dd u: Ad = Phi, Dd = Gamma1, Bd = Gamma0 + Phi Gamma1
        d_phi = np.max(np.abs(Ad - Phi))
        d_g1 = np.max(np.abs(Dd[:, 0] - G1))
        d_g0 = np.max(np.abs((Bd[:, 0] - Ad @ Dd[:, 0]) - G0))
        print(f"  {name}: vs cont2discrete(foh): |dPhi| {d_phi:.1e} |dGamma0| {d_g0:.1e} "
              f"|dGamma1| {d_g1:.1e}; Gamma0+Gamma1 vs (I-Phi)[:,0]: "
              f"{np.max(np.abs(G0 + G1 - (np.eye(2) - Phi)[:, 0])):.1e}")
        assert max(d_phi, d_g0, d_g1) < 1e-12
        mats[name] = (Phi, G0, G1, w0, zeta)
        out_axes[name] = {
            "f0_hz": p["f0_hz"], "zeta": zeta, "omega0": w0,
            "Phi": fl(Phi), "Gamma0": fl(G0), "Gamma1": fl(G1),
            "check_vs_cont2discrete_foh_max_abs_diff": float(max(d_phi, d_g0, d_g1)),
        }

    # Test vector, X axis: smoothstep 0 -> 10 mm over 0.2 s, then held for 0.3 s.
    Phi, G0, G1, w0, zeta = mats["X"]
    n_ramp = 200
    n_total = 500
    n = np.arange(n_total + 1)
    s = np.clip(n * T / 0.2, 0.0, 1.0)
    u = 10.0 * (3 * s ** 2 - 2 * s ** 3)
    u[n >= n_ramp] = 10.0
    x = np.zeros(2)
    pos, vel = [0.0], [0.0]
    for k in range(n_total):
        x = Phi @ x + G0 * u[k] + G1 * u[k + 1]
        pos.append(x[0])
        vel.append(x[1])
    pos, vel = np.array(pos), np.array(vel)
    acc = w0 * w0 * (u - pos) - 2 * zeta * w0 * vel

    # independent check: solve_ivp on the piecewise-linear command
    tt = n * T

    def rhs(t, st):
        uu = np.interp(t, tt, u)
        return [st[1], w0 * w0 * (uu - st[0]) - 2 * zeta * w0 * st[1]]

    state = np.zeros(2)
    ivp_pos = [0.0]
    for k in range(n_total):
        sol = scipy.integrate.solve_ivp(rhs, (tt[k], tt[k + 1]), state, method="DOP853",
                                        rtol=1e-12, atol=1e-14)
        state = sol.y[:, -1]
        ivp_pos.append(state[0])
    d_ivp = float(np.max(np.abs(np.array(ivp_pos) - pos)))
    print(f"  X test vector: max|pos - solve_ivp| = {d_ivp:.2e} mm; final pos "
          f"{pos[-1]:.9f}, max |acc| {np.max(np.abs(acc)):.4f} mm/s^2")

    dump("plant_foh.json", {
        "generated_by": GENERATED_BY,
        "description": (
            "Plant y'' = omega0^2 (u - y) - 2 zeta omega0 y', state x = [position, "
            "velocity], input u = position command, linear between samples (first-order "
            "hold). Exact discretization x_{n+1} = Phi x_n + Gamma0 u_n + Gamma1 u_{n+1}, "
            "from scipy.linalg.expm of the augmented matrix [[A, B, 0], [0, 0, 1], "
            "[0, 0, 0]] * T (state [x, u, du/dt]), checked against "
            "scipy.signal.cont2discrete(method='foh') (whose state is x - Gamma1 u: "
            "Ad = Phi, Dd = Gamma1, Bd = Gamma0 + Phi Gamma1)."),
        "T": T,
        "axes": out_axes,
        "test_vector": {
            "axis": "X",
            "description": (
                "u_n = 10 * (3 s^2 - 2 s^3), s = min(n T / 0.2, 1), n = 0..500 (0.2 s "
                "ramp, then held at 10 mm for 0.3 s); plant at rest at 0; position and "
                "velocity from the FOH recurrence; acceleration = omega0^2 (u_n - y_n) - "
                "2 zeta omega0 y'_n. Checked against solve_ivp (DOP853, rtol 1e-12) on "
                "the linearly interpolated command: max_abs_diff_vs_solve_ivp."),
            "t": fl(tt), "u": fl(u),
            "position": fl(pos), "velocity": fl(vel), "acceleration": fl(acc),
            "max_abs_diff_vs_solve_ivp": d_ivp,
        },
    })


def main():
    print(f"numpy {np.__version__}, scipy {scipy.__version__}, python {sys.version.split()[0]}")
    gen_butterworth()
    shapers, common = gen_zvd()
    gen_deviation(shapers, common)
    gen_plant_foh()


if __name__ == "__main__":
    main()
