"""Benchmark of auvdepth.models.nonlinear: a 200 s closed-loop DSRV run at h = 0.02 s (10 000
steps).

Run by hand: ``python benchmarks/bench_nonlinear.py``. Prints the best-of-N wall time of each
case and the speed-up against two baselines measured in the same process:

* ``PVS-style Euler loop``: the DSRV equations of MSS DSRV.m / PythonVehicleSimulator
  DSRV.dynamics integrated the way PythonVehicleSimulator runs them (its ``mainLoop.simulate``):
  numpy state vectors nu, eta of length 6, a ``dynamics`` method that allocates nu_dot and
  returns new arrays, an Euler step of the stern-plane lag, ``attitudeEuler``-style
  kinematics with 3x3 rotation matrices, and the record grown with ``np.vstack`` each step.
* ``same, preallocated``: the identical loop writing into a preallocated array; the fairer
  baseline, since growing the record is quadratic in the number of steps.

Each ``simulate_nonlinear`` case runs twice: ``backend='python'`` (plain-float RK4) and
``backend='numba'`` (the same loop compiled; optional extra ``auvdepth[fast]``, skipped without
numba). The numba first-call cost (compile, or load from numba's on-disk cache) is printed and
kept out of the timed runs.

Both baselines are written here from the published equations (not copied); the controller is
the paper's PD (Table II, A_m = 2) sampled at h, derivative on the measurement, in every case.
The stern plane is limited to 20 deg with a 1.0 s lag, as in DSRV.py. The last column checks
that the runs agree (largest depth difference to the RK4 run [m]; Euler's first-order error).
"""

from __future__ import annotations

import importlib.util
import math
import time

import numpy as np

from auvdepth.models.controller import ControllerGains
from auvdepth.models.nonlinear import build_nonlinear_model
from auvdepth.simulation.nonlinear import simulate_nonlinear

T_END, DT, REPEAT = 200.0, 0.02, 5
GAINS = ControllerGains(kp=0.2236, kd=0.3401)  # Kadam & Tiwari Table II, A_m = 2
LIMIT = math.radians(20.0)  # DSRV.py deltaMax
T_DELTA = 1.0  # DSRV.py T_delta


class EulerDSRV:
    """DSRV.m's equations with numpy arrays and an Euler step, in the PVS style."""

    def __init__(self) -> None:
        self.U0 = 4.11
        iy, m = 0.001925, 0.036391
        mqdot, zqdot, mwdot, zwdot = -0.001573, -0.000130, -0.000146, -0.031545
        self.m11, self.m12 = m - zwdot, -zqdot
        self.m21, self.m22 = -mwdot, iy - mqdot
        self.det = self.m11 * self.m22 - self.m12 * self.m21
        self.Zq, self.Zw, self.Zd = -0.017455, -0.043938, 0.027695
        self.Mq, self.Mw, self.Md = -0.01131, 0.011175, -0.012797

    def dynamics(self, eta, nu, u_actual, u_control, h):
        delta_c, delta = u_control[0], u_actual[0]
        w, q, theta = nu[2], nu[4], eta[4]
        U = math.sqrt(self.U0**2 + w**2)
        m_theta = -0.156276 / U**2
        if abs(delta) >= LIMIT:
            delta = np.sign(delta) * LIMIT
        Z = self.Zq * q + self.Zw * w + self.Zd * delta
        M = self.Mq * q + self.Mw * w + m_theta * theta + self.Md * delta
        nu_dot = np.zeros(6)
        nu_dot[2] = (self.m22 * Z - self.m12 * M) / self.det
        nu_dot[4] = (-self.m21 * Z + self.m11 * M) / self.det
        delta_dot = (delta_c - delta) / T_DELTA
        nu = nu + h * nu_dot
        delta = delta + h * delta_dot
        nu[0] = self.U0
        return nu, np.array([delta], float)


def rotation(phi, theta, psi):
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array(
        [
            [cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
            [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
            [-st, ct * sf, ct * cf],
        ]
    )


def euler_rates(phi, theta):
    sf, cf, tt, ct = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    return np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])


def attitude_euler(eta, nu, h):
    eta[0:3] = eta[0:3] + h * (rotation(eta[3], eta[4], eta[5]) @ nu[0:3])
    eta[3:6] = eta[3:6] + h * (euler_rates(eta[3], eta[4]) @ nu[3:6])
    return eta


def baseline(grow: bool) -> np.ndarray:
    vehicle = EulerDSRV()
    n = round(T_END / DT)
    eta = np.zeros(6)
    nu = np.array([vehicle.U0, 0, 0, 0, 0, 0], float)
    u_actual = np.array([0.0])
    record = np.empty((0, 14)) if grow else np.empty((n + 1, 14))
    z_prev = 0.0
    for i in range(n + 1):
        z = eta[2]
        u_control = np.array([GAINS.kp * (1.0 - z) - GAINS.kd * (z - z_prev) / DT], float)
        z_prev = z
        signals = np.concatenate([eta, nu, u_control, u_actual])
        if grow:
            record = np.vstack([record, signals])
        else:
            record[i] = signals
        nu, u_actual = vehicle.dynamics(eta, nu, u_actual, u_control, DT)
        eta = attitude_euler(eta, nu, DT)
    return record[:, 2]


def best_of(fn, repeat=REPEAT):
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    dsrv = build_nonlinear_model("dsrv", "fossen")
    backends = ["python"]
    if importlib.util.find_spec("numba") is not None:
        backends.append("numba")
        t0 = time.perf_counter()
        simulate_nonlinear(dsrv, GAINS, t_end=1.0, dt=DT, backend="numba")
        first = time.perf_counter() - t0
        print(f"numba first call (import, compile or cache load, 50 steps): {first:.2f} s")
    else:
        print("numba not installed: python backend only (pip install auvdepth[fast])")

    def ours(backend="python"):
        return simulate_nonlinear(
            dsrv,
            GAINS,
            t_end=T_END,
            dt=DT,
            saturation=LIMIT,
            actuator_time_constant=T_DELTA,
            backend=backend,
        )

    reference = ours().depth
    runs = {
        "DSRV fossen (= DSRV.m)": (
            dsrv,
            GAINS,
            {"saturation": LIMIT, "actuator_time_constant": T_DELTA},
        ),
        "DSRV nondimensional": ("dsrv", GAINS, {"saturation": LIMIT}),
        "REMUS 100 (quadratic drag)": ("remus-100", ControllerGains(kp=0.5, kd=0.5), {}),
        "NPS AUV II (cross-flow integral)": ("nps-auv-ii", GAINS, {}),
    }
    cases = {
        "PVS-style Euler loop (np.vstack record, as mainLoop)": lambda: baseline(True),
        "same, preallocated record": lambda: baseline(False),
    }
    for label, (vehicle, gains, kw) in runs.items():
        for backend in backends:
            cases[f"simulate_nonlinear, {label}, rk4 {backend}"] = (
                lambda v=vehicle, g=gains, k=kw, b=backend: simulate_nonlinear(
                    v, g, t_end=T_END, dt=DT, backend=b, **k
                )
            )
    if "numba" in backends:
        same = np.max(np.abs(ours("numba").depth - reference))
        print(f"numba vs python backend, DSRV fossen: max |dz| = {same:.1e} m")
    times = {name: best_of(fn, 1 if "vstack" in name else REPEAT) for name, fn in cases.items()}
    base_grow = times["PVS-style Euler loop (np.vstack record, as mainLoop)"]
    base_flat = times["same, preallocated record"]
    print(f"{T_END:g} s at h = {DT:g} s ({round(T_END / DT)} steps), best of {REPEAT}")
    header = f"{'case':66s} {'time [ms]':>10s} {'x vs PVS':>9s} {'x vs prealloc':>14s}"
    print(header + f" {'max |dz| [m]':>13s}")
    for name, t in times.items():
        dz = ""
        if "Euler" in name or "preallocated" in name:
            depth = cases[name]()
            dz = f"{np.max(np.abs(np.asarray(depth) - reference)):13.2e}"
        print(f"{name:66s} {1e3 * t:10.2f} {base_grow / t:9.1f} {base_flat / t:14.1f} {dz}")


if __name__ == "__main__":
    main()
