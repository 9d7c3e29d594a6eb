"""Benchmark: ``balbot identify``'s estimator on a 20 s, 200 Hz log, 5 keys, beside a peer.

Run:  python benchmarks/bench_identify.py [--repeat N] [--duration S]

The log: the example robot (examples/robot.toml) in balbot's firmware-faithful loop at
200 Hz with a 2 ms delay, IMU noise (0.1 deg tilt, 0.2 deg/s gyro), a 0.3 deg/s gyro bias,
a 0.5 deg IMU mounting offset and 2048-count encoders, balancing in place while a PRBS
torque (tilt and yaw, new level every 50 ms) excites it. Keys fitted: l, Jy, Jz,
gyro_bias_dps, tilt_offset_deg, from a start 20-30 % off.

* balbot: :func:`balbot_cli.identify.identify` as the CLI will call it, everything
  included (both segment lengths, the identifiability checks, the covariance with its
  sandwich, the replay of the log for the fits and the whiteness), warm (the compiled
  predictor loaded from numba's cache), best of N;
* peer: the same estimator written plainly: eqs. (12)-(13) vectorised over the segments
  in numpy, integrated by the same fixed-step RK4 with the same ZOH pieces, solved by
  ``scipy.optimize.least_squares`` (trust-region reflective, finite differences grouped
  by the sparsity of the multiple-shooting Jacobian), the same two segment lengths and
  noise re-weighting, and the Gauss-Newton covariance from its final Jacobian: estimation
  and covariance only (less work than balbot's row), same log, same process.

Both must agree on every estimate within a tenth of its sd; the ratio is reported.

* the command: ``balbot identify LOG --config START --fit l,Jy,Jz,gyro_bias_dps,tilt_offset_deg
  --json`` on the same log written as a ``balbot-telemetry/1`` file, in a fresh process each
  time (start-up, imports, reading and parsing the log, the library call, the JSON), warm
  (numba's cache on disk filled by the first run), best of N; its estimates must be the
  library call's. The machine's load (1-minute average) is printed before and after.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("l", "Jy", "Jz", "gyro_bias_dps", "tilt_offset_deg")
TS, DELAY, TILT_OFFSET, BIAS = 0.005, 0.002, math.radians(0.5), math.radians(0.3)


class Excited:
    """The sampled controller with a PRBS torque added (tilt and yaw) and a tilt offset seen."""

    name = "excited"

    def __init__(self, inner, amp: float, yaw_amp: float, seed: int) -> None:
        self.inner, self.amp, self.yaw_amp = inner, amp, yaw_amp
        self.levels = np.random.default_rng(seed).choice([-1.0, 1.0], size=(100000, 2))

    def initial(self):
        return (*self.inner.initial(), 0.0)

    def step(self, state, meas, ref):
        k = int(state[-1])
        m = list(meas)
        m[3] += TILT_OFFSET
        new, out = self.inner.step(tuple(state[:-1]), m, ref)
        lv = self.levels[k // 10]
        t1 = out[0] + self.amp * lv[0] + self.yaw_amp * lv[1]
        t2 = out[1] + self.amp * lv[0] - self.yaw_amp * lv[1]
        return (*new, float(k + 1)), (t1, t2, t1, t2, False)


def make_log(duration: float):
    from balbot_cli.config import load_config
    from balbot_cli.controller import SampledController
    from balbot_cli.identify import telemetry_from_firmware
    from balbot_cli.model import initial_state
    from balbot_cli.pipeline import law_from_config
    from balbot_cli.reference import line_reference
    from balbot_cli.simulation import FirmwareSettings, SensorModel, SimulationSettings, simulate_firmware

    law = law_from_config(load_config(ROOT / "examples" / "robot.toml"))
    fw = FirmwareSettings(sample_time=TS, delay=DELAY)
    sensors = SensorModel(
        tilt_noise=math.radians(0.1), gyro_noise=math.radians(0.2), gyro_bias=BIAS, encoder_cpr=2048, seed=7
    )
    res = simulate_firmware(
        law=law,
        reference=line_reference((0.0, 0.0), 0.0, 0.0),
        x0=initial_state(law.robot),
        duration=duration,
        settings=SimulationSettings(output_dt=TS),
        firmware=fw,
        sensors=sensors,
        controller=Excited(SampledController(law, TS), 1.0, 0.3, seed=11),
    )
    log = telemetry_from_firmware(res, firmware=fw, sensors=sensors, source="bench.csv")
    return log, law.robot  # its tilt is what the controller used: the mounting offset once


# ---------------------------------------------------------------------------------------
# the peer: plain numpy + scipy.optimize.least_squares
# ---------------------------------------------------------------------------------------


def peer_dynamics(x: np.ndarray, tau1: np.ndarray, tau2: np.ndarray, c) -> np.ndarray:
    """Eqs. (12)-(13) for a batch of states ``x`` (S, 6) = (phi1, phi2, alpha, w3, v, w5)."""
    _rb, inv_r, b2r, ml, jxz, m11, m22, mlg, jx_ml2, jz, j5w = c
    alpha, w3, w4, w5 = x[:, 2], x[:, 3], x[:, 4], x[:, 5]
    sa, ca = np.sin(alpha), np.cos(alpha)
    s2a = 2.0 * sa * ca
    m12 = ml * ca
    u2 = tau1 + tau2
    f3 = -u2 + 0.5 * jxz * w5 * w5 * s2a + mlg * sa
    f4 = u2 * inv_r + ml * sa * (w5 * w5 + w3 * w3)
    det = m11 * m22 - m12 * m12
    dw3 = (m22 * f3 - m12 * f4) / det
    dw4 = (m11 * f4 - m12 * f3) / det
    j5 = jx_ml2 * sa * sa + jz * ca * ca + j5w
    dw5 = (b2r * (tau1 - tau2) - jxz * w3 * w5 * s2a - ml * w4 * w5 * sa) / j5
    fwd = w4 * inv_r - w3
    half = b2r * w5
    return np.column_stack([fwd + half, fwd - half, w3, dw3, dw4, dw5])


def peer_rk4(x, t1, t2, c, h):
    k1 = peer_dynamics(x, t1, t2, c)
    k2 = peer_dynamics(x + 0.5 * h * k1, t1, t2, c)
    k3 = peer_dynamics(x + 0.5 * h * k2, t1, t2, c)
    k4 = peer_dynamics(x + h * k3, t1, t2, c)
    return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class Peer:
    """Multiple shooting on ``length``-sample segments, one least_squares problem."""

    def __init__(self, log, robot, length: int) -> None:
        from balbot_cli.identify.segments import first_sample

        self.robot, self.length = robot, length
        n = len(log)
        k0 = first_sample(TS, DELAY)
        self.starts = k0 + length * np.arange((n - k0) // length)
        idx = self.starts[:, None] + np.arange(length)[None, :]
        self.y = np.stack([log.tilt, log.tilt_rate, log.phi1, log.phi2], axis=-1)[idx]  # (S, L, 4)
        frac = DELAY / TS  # the delay is below one sample here
        self.frac = frac
        tau = np.column_stack([log.tau1, log.tau2])
        prev = np.vstack([tau[:1], tau[:-1]])
        self.ta = prev[idx]  # first piece of each interval: the previous row's torque
        self.tb = tau[idx]
        d2 = self.y[:, 2:] - 2 * self.y[:, 1:-1] + self.y[:, :-2]
        self.sigma = np.sqrt(np.mean(d2 * d2, axis=(0, 1)) / 6.0) + 1e-12
        self.n_seg = len(self.starts)

    def unpack(self, p):
        from balbot_cli.model import model_constants

        th = p[: len(KEYS)]
        r = self.robot
        robot = replace(r, l=r.l * math.exp(th[0]), Jy=r.Jy * math.exp(th[1]), Jz=r.Jz * math.exp(th[2]))
        bias, offset = math.radians(th[3]), math.radians(th[4])
        return model_constants(robot), bias, offset, p[len(KEYS) :].reshape(self.n_seg, 6)

    def predict(self, p):
        c, bias, offset, z = self.unpack(p)
        x = z.copy()
        out = np.empty((self.n_seg, self.length, 4))
        ha, hb = self.frac * TS, (1.0 - self.frac) * TS
        for j in range(self.length):
            out[:, j] = np.column_stack([x[:, 2] + offset, x[:, 3] + bias, x[:, 0], x[:, 1]])
            if j == self.length - 1:
                break
            x = peer_rk4(x, self.ta[:, j, 0], self.ta[:, j, 1], c, ha)
            x = peer_rk4(x, self.tb[:, j, 0], self.tb[:, j, 1], c, hb)
        return out

    def residual(self, p):
        return ((self.predict(p) - self.y) / self.sigma).ravel()

    def sparsity(self):
        from scipy.sparse import lil_matrix

        m = self.n_seg * self.length * 4
        nk = len(KEYS)
        s = lil_matrix((m, nk + 6 * self.n_seg), dtype=int)
        s[:, :nk] = 1
        rows = self.length * 4
        for i in range(self.n_seg):
            s[i * rows : (i + 1) * rows, nk + 6 * i : nk + 6 * (i + 1)] = 1
        return s

    def guess(self, offset: float, bias: float) -> np.ndarray:
        m = 6
        tc = np.arange(m) * TS
        tc = tc - tc.mean()
        slope = np.einsum("j,sjc->sc", tc, self.y[:, :m]) / float(np.sum(tc * tc))
        w3 = self.y[:, 0, 1] - bias
        v = self.robot.r * (0.5 * (slope[:, 2] + slope[:, 3]) + w3)
        w5 = self.robot.r / self.robot.b * (slope[:, 2] - slope[:, 3])
        return np.column_stack([self.y[:, 0, 2], self.y[:, 0, 3], self.y[:, 0, 0] - offset, w3, v, w5]).ravel()


def peer_identify(log, start):
    from scipy.optimize import least_squares

    def solve(pb, p0):
        sol = least_squares(pb.residual, p0, jac_sparsity=pb.sparsity(), method="trf", x_scale="jac")
        e = (pb.predict(sol.x) - pb.y).reshape(-1, 4)
        pb.sigma = np.sqrt(np.mean(e * e, axis=0)) + 1e-12
        sol = least_squares(pb.residual, sol.x, jac_sparsity=pb.sparsity(), method="trf", x_scale="jac")
        return sol

    nk = len(KEYS)
    short = Peer(log, start, 20)
    p0 = np.concatenate([np.zeros(nk), short.guess(0.0, 0.0)])
    s1 = solve(short, p0)
    long_ = Peer(log, start, 100)
    z = s1.x[nk:].reshape(short.n_seg, 6)[::5][: long_.n_seg]
    long_.sigma = short.sigma
    s2 = solve(long_, np.concatenate([s1.x[:nk], z.ravel()]))
    jac = s2.jac.toarray() if hasattr(s2.jac, "toarray") else s2.jac
    dof = jac.shape[0] - jac.shape[1]
    cov = np.linalg.inv(jac.T @ jac) * float(np.sum(s2.fun**2)) / dof
    th, sd = s2.x[:nk], np.sqrt(np.diag(cov)[:nk])
    base = [start.l, start.Jy, start.Jz]
    values = [b * math.exp(t) for b, t in zip(base, th[:3], strict=True)] + [
        math.degrees(math.radians(t)) for t in th[3:]
    ]
    sds = [v * s for v, s in zip(values[:3], sd[:3], strict=True)] + list(sd[3:])
    return dict(zip(KEYS, zip(values, sds, strict=True), strict=True))


def best_of(fn, repeat):
    """Best wall time of ``repeat`` calls, the CPU time (all threads) of that call, the result."""
    best, cpu, out = math.inf, math.inf, None
    for _ in range(repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        t, c = time.perf_counter() - t0, time.process_time() - c0
        if t < best:
            best, cpu = t, c
    return best, cpu, out


def start_config(start) -> str:
    """examples/robot.toml with the start's l, Jy, Jz and the log's [firmware] (sample time, delay)."""
    import re

    text = (ROOT / "examples" / "robot.toml").read_text(encoding="utf-8")
    for key in ("l", "Jy", "Jz"):
        text = re.sub(rf"^{key} = [0-9.]+", f"{key} = {getattr(start, key)!r}", text, count=1, flags=re.M)
    return text + f"\n[firmware]\nsample_time = {TS!r}\ndelay = {DELAY!r}\n"


def command_run(log, start, repeat: int):
    """``balbot identify`` on the log as a file, fresh processes: (best wall, its child CPU, JSON, first wall)."""
    import json

    from balbot_cli.identify import format_telemetry

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "bench.csv").write_text(format_telemetry(log))
        (folder / "start.toml").write_text(start_config(start))
        cmd = [sys.executable, "-m", "balbot_cli", "identify", "bench.csv", "-c", "start.toml", "--fit", ",".join(KEYS),
               "--json"]  # fmt: skip
        best, cpu, out, first = math.inf, math.inf, "", math.nan
        for i in range(repeat + 1):
            before = os.times()
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, check=True)
            t = time.perf_counter() - t0
            after = os.times()
            c = (after.children_user - before.children_user) + (after.children_system - before.children_system)
            if i == 0:
                first = t  # fills numba's cache on a fresh checkout
                continue
            if t < best:
                best, cpu, out = t, c, proc.stdout
    return best, cpu, json.loads(out), first


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=20.0, help="log length, s")
    args = ap.parse_args()
    from balbot_cli.identify import SensorNuisances, identify

    log, truth = make_log(args.duration)
    start = replace(truth, l=truth.l * 1.2, Jy=truth.Jy * 0.8, Jz=truth.Jz * 1.3)
    nuis = SensorNuisances()

    def ours():
        return identify([log], robot=start, nuisances=nuis, fit=KEYS, horizon=0.5, delay=DELAY)

    t_load = time.perf_counter()
    ours()  # loads (or compiles) the predictor
    t_load = time.perf_counter() - t_load
    t_ours, c_ours, res = best_of(ours, args.repeat)
    t_peer, c_peer, peer = best_of(lambda: peer_identify(log, start), max(1, args.repeat // 2))
    load_before = os.getloadavg()[0]
    t_cmd, c_cmd, doc, t_first = command_run(log, start, args.repeat)
    load_after = os.getloadavg()[0]
    truth_v = {"l": truth.l, "Jy": truth.Jy, "Jz": truth.Jz, "gyro_bias_dps": math.degrees(BIAS),
               "tilt_offset_deg": math.degrees(TILT_OFFSET)}  # fmt: skip
    print(f"machine: {platform.machine()} {platform.processor() or ''} python {platform.python_version()}, "
          f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.2f} (around the command's runs: "
          f"{load_before:.2f} before, {load_after:.2f} after)")  # fmt: skip
    print(f"log: {len(log)} samples at {1 / log.sample_time:g} Hz ({args.duration:g} s), keys {', '.join(KEYS)}")
    print(f"{'key':16s} {'truth':>10s} {'balbot':>12s} {'sd':>10s} {'peer':>12s} {'sd':>10s} {'|diff|/sd':>9s}")
    worst = 0.0
    for key in KEYS:
        e = res.estimate(key)
        pv, ps = peer[key]
        diff = abs(e.value - pv) / e.sd
        worst = max(worst, diff)
        print(f"{key:16s} {truth_v[key]:10.5g} {e.value:12.6g} {e.sd:10.3g} {pv:12.6g} {ps:10.3g} {diff:9.3f}")
    print(f"balbot identify (everything, warm): {t_ours:7.3f} s wall, {c_ours:6.3f} s CPU"
          f"   (first call in this process {t_load:.2f} s)")  # fmt: skip
    print(f"peer (numpy + least_squares):       {t_peer:7.3f} s wall, {c_peer:6.3f} s CPU")
    print(f"ratio peer / balbot: {t_peer / t_ours:.1f} x wall, {c_peer / c_ours:.1f} x CPU"
          f"   (estimates agree within {worst:.3f} sd)")  # fmt: skip
    # the file holds 12 significant digits of each cell: the same estimates to far below their sds
    off = max(abs(doc["estimates"][k]["value"] - res.estimate(k).value) / res.estimate(k).sd for k in KEYS)
    print(
        f"balbot identify, the command (warm):  {t_cmd:7.3f} s wall, {c_cmd:6.3f} s CPU   (a fresh process each: "
        f"start-up, parse, the call, JSON; {t_cmd - t_ours:.2f} s beyond the library call)"
    )
    print(f"  its first run (fills numba's cache when empty) {t_first:.2f} s; its estimates are the library call's "
          f"within {off:.1e} sd")  # fmt: skip
    fits = ", ".join(f"{c} {f:.1f}" for c, f in zip(res.logs[0].channels, res.logs[0].fit, strict=True))
    print(f"fit: {res.fit_estimation:.2f} % ({fits})")


if __name__ == "__main__":
    main()
