"""The reference-state (acceleration) feedforward of the tilt law, ``[controller.inner] acceleration_feedforward``.

Checked against: the nonlinear model of eq. (12) (the reference state holds the
reference's acceleration with no tilt acceleration, to first order in the lean);
python-control's transfer functions of eq. (31) (with the feedforward the speed error
is O(s^3): a speed quadratic in time is tracked without error, the paper's law is of
type 1); the linearisation of the whole closed loop along the figure eight (identical
with and without it: a feedforward moves no eigenvalue); the linear along-track model
of ``analysis.along_track_matrix`` (its periodic response to the figure eight's speed
predicts the lag with and without the feedforward, on random robots); the compiled
batch engine against the single run; and the config, the summary, the C export.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil

import control
import numpy as np
import pytest
from typer.testing import CliRunner

from balbot_cli import analysis as an
from balbot_cli.cli.app import app
from balbot_cli.config import default_config_text, load_config, loads_config
from balbot_cli.controller import control_torques
from balbot_cli.design import acceleration_feedforward, inner_loop_gains
from balbot_cli.model import dynamics, linearize
from balbot_cli.pipeline import law_from_config, run_pipeline
from balbot_cli.pipeline.robust import _laws
from balbot_cli.pipeline.summary import summarize
from balbot_cli.reference import figure8_reference
from balbot_cli.simulation import SIGNAL_NAMES, simulate
from balbot_cli.simulation.batch import ReferenceSpec, simulate_batch
from balbot_cli.tune.search import Candidate, candidate_config

CFG = load_config(None)
LAW = law_from_config(CFG)
runner = CliRunner()
EIGHT = dict(center=(0.0, 0.0), size=2.0, period=20.0)


def ff_text(extra: str = "") -> str:
    text = default_config_text()
    assert "poles = [-4.0, -6.0, -8.0]" in text
    return text.replace("poles = [-4.0, -6.0, -8.0]", "poles = [-4.0, -6.0, -8.0]\nacceleration_feedforward = true", 1)


def with_ff(law, on: bool = True, a0: float | None = None):
    law = dataclasses.replace(law, acceleration_ff=acceleration_feedforward(law.robot) if on else None)
    if a0 is not None:
        law = dataclasses.replace(law, outer=dataclasses.replace(law.outer, a0=a0))
    return law


def random_design(random_robot, seed: int, n: int):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        p = random_robot(rng)
        out.append(dataclasses.replace(LAW, robot=p, gains=inner_loop_gains(p, (-4.0, -6.0, -8.0))))
    return out


# --------------------------------------------------------------------------- the reference state


def test_reference_state_holds_the_acceleration_in_the_nonlinear_model(random_robot):
    """eq. (12) at (alpha_r, alpha' = 0, theta' = theta_r') with u2 = u_r: alpha'' = 0, v' = v_r', to first order."""
    rng = np.random.default_rng(1)
    for _ in range(30):
        p = random_robot(rng)
        ff = acceleration_feedforward(p)
        a = rng.uniform(-1, 1) * p.g
        thd = rng.uniform(-1.5, 1.5) * math.sqrt(p.g / p.l)
        if ff.mlg + ff.q * thd**2 < 0.5 * ff.mlg:  # the clipped region: no quasi-static lean
            continue
        res = []
        for scale in (1e-3, 1e-4):
            alpha_r, _, u_r = ff.reference_state(scale * a, 0.0, thd, 0.0)
            state = np.array([0.0, 0.0, 0.0, 0.0, alpha_r, 0.0, rng.uniform(-2, 2), thd])
            ds = dynamics(state, np.array([u_r / 2, u_r / 2]), p)
            res.append((ds[5] / (scale * a) * p.l, ds[6] / (scale * a) - 1.0))  # alpha'' l / v_r', v' / v_r' - 1
        # the residuals (relative) are O(alpha): ten times smaller at a ten times smaller acceleration
        for k in (0, 1):
            assert abs(res[1][k]) <= 0.11 * abs(res[0][k]) + 1e-9, (res, p)
            assert abs(res[0][k]) < 1e-2


def test_reference_state_rate_is_the_time_derivative():
    """alpha_r' is d/dt alpha_r along the reference (central differences on the figure eight)."""
    ff = acceleration_feedforward(LAW.robot)
    ref = figure8_reference(**EIGHT)
    for t in np.linspace(0.3, 19.7, 23):
        h = 1e-5
        r, rp, rm = ref(t), ref(t + h), ref(t - h)
        num = (
            ff.reference_state(rp.speed_dot, 0.0, rp.theta_dot, 0.0)[0]
            - ff.reference_state(rm.speed_dot, 0.0, rm.theta_dot, 0.0)[0]
        ) / (2 * h)
        got = ff.reference_state(r.speed_dot, r.speed_ddot, r.theta_dot, r.theta_ddot)[1]
        assert got == pytest.approx(num, rel=1e-6, abs=1e-9)


def test_speed_rates_are_the_derivatives_of_the_speed():
    ref = figure8_reference(**EIGHT)
    h = 1e-5
    for t in np.linspace(0.0, 20.0, 41):
        r = ref(t)
        assert r.speed_dot == pytest.approx((ref(t + h).speed - ref(t - h).speed) / (2 * h), rel=1e-7, abs=1e-9)
        assert r.speed_ddot == pytest.approx(
            (ref(t + h).speed_dot - ref(t - h).speed_dot) / (2 * h), rel=1e-6, abs=1e-8
        )
        assert ref.raw(t)[8:] == (r.speed_dot, r.speed_ddot)


def _tf_poly(sys):
    """(num, den) of a SISO python-control system, highest power first."""
    tf = control.tf(sys)
    return np.atleast_1d(np.squeeze(tf.num[0][0])), np.atleast_1d(np.squeeze(tf.den[0][0]))


def test_speed_error_is_third_order_with_python_control(random_robot):
    """On eq. (31): v/v_r = T(s) + s G(s) (N1 + N2 s), T the closed inner loop from v_d, G from an added u2.

    The paper's law: 1 - T(s) = tau s + O(s^2) (a ramp in v_r leaves a constant speed error
    tau v_r'); with the feedforward (N1, N2 its torque per v_r' and per v_r'') the error
    1 - v/v_r is O(s^3): a speed quadratic in time is tracked without error.
    """
    for law in random_design(random_robot, 3, 12):
        p, g = law.robot, law.gains
        A, B = linearize(p)
        K = g.as_array()[None, :]
        C = np.array([[0.0, 0.0, 1.0]])
        T = control.ss(A - B @ K, B * g.k20, C, 0.0)
        G = control.ss(A - B @ K, B, C, 0.0)
        ff = acceleration_feedforward(p)
        n1 = ff.torque(g, 1.0, 0.0, 0.0, 0.0)
        n2 = ff.torque(g, 0.0, 1.0, 0.0, 0.0)
        s = control.tf("s")
        err_paper = 1 - control.tf(T)
        err_ff = 1 - (control.tf(T) + s * control.tf(G) * (n1 + n2 * s))
        for err, order in ((err_paper, 1), (err_ff, 3)):
            num, den = _tf_poly(err)
            low = num[::-1]  # lowest power first
            scale = max(abs(c) for c in low) + abs(den[-1])
            assert all(abs(c) <= 1e-9 * scale for c in low[:order]), (order, low)
            assert abs(low[order]) > 1e-6 * scale  # and not higher: the order is exact
        # the paper's law lags by tau = -T'(0): the feedforward's torque per v_r' is k20 tau
        num, den = _tf_poly(T)
        tau = -(num[-2] * den[-1] - num[-1] * den[-2]) / den[-1] ** 2
        assert n1 == pytest.approx(g.k20 * tau, rel=1e-9)


def test_quadratic_speed_is_tracked_without_error_on_eq31():
    """control.forced_response of eq. (31) with the law (32): v_r = 0.3 + 0.5 t - 0.1 t^2."""
    p, g = LAW.robot, LAW.gains
    A, B = linearize(p)
    K = g.as_array()[None, :]
    ff = acceleration_feedforward(p)
    t = np.linspace(0.0, 6.0, 3001)
    v_r = 0.3 + 0.5 * t - 0.1 * t**2
    a_r, j_r = 0.5 - 0.2 * t, np.full_like(t, -0.2)
    alpha_r, alpha_r_dot, _ = ff.reference_state(0.5, -0.2, 0.0, 0.0)
    x0 = np.array([alpha_r, alpha_r_dot, 0.3])
    sys = control.ss(A - B @ K, B, np.eye(3), 0.0)
    with_ff = g.k20 * v_r + np.array([ff.torque(g, a, j, 0.0, 0.0) for a, j in zip(a_r, j_r, strict=True)])
    v_ff = control.forced_response(sys, t, with_ff, X0=x0).outputs[2]
    v_paper = control.forced_response(sys, t, g.k20 * v_r, X0=x0).outputs[2]
    assert np.max(np.abs(v_ff - v_r)) < 1e-6
    assert np.max(np.abs(v_paper - v_r)[t > 3]) > 0.05  # the paper's law lags by ~ tau v_r'


# --------------------------------------------------------------------------- no eigenvalue moves


def test_the_feedback_is_unchanged_along_the_figure8():
    """d(tau1, tau2)/d(state) of the controller near the figure eight: the same with and without it.

    The feedforward is a function of time only, so the linearised closed loop about any
    motion, A + B dtau/dx, has the feedback of the paper's law (the motion itself, and
    with it A and B of the nonlinear plant, is what the feedforward changes).
    """
    ref = figure8_reference(**EIGHT)
    off, on = with_ff(LAW, False, 0.5), with_ff(LAW, True, 0.5)
    rng = np.random.default_rng(4)
    moved = 0.0
    for t in rng.uniform(0, 20, 8):
        r = ref(t)
        half = LAW.robot.b * r.theta / (2 * LAW.robot.r)
        s0 = np.array([r.pos[0], r.pos[1], half, -half, 0.0, 0.0, r.speed, r.theta_dot])
        s0 = s0 + rng.normal(scale=0.02, size=8)
        moved = max(
            moved, float(np.max(np.abs(control_torques(s0, r, on).tau_raw - control_torques(s0, r, off).tau_raw)))
        )
        for i in range(8):
            e = np.zeros(8)
            e[i] = 1e-6
            j = [
                (control_torques(s0 + e, r, law, 1.0).tau_raw - control_torques(s0 - e, r, law, 1.0).tau_raw) / 2e-6
                for law in (off, on)
            ]
            np.testing.assert_allclose(j[1], j[0], rtol=1e-7, atol=1e-7)
    assert moved > 1e-2  # the feedforward does act


@pytest.mark.slow
def test_cascade_eigenvalues_and_margins_are_unchanged():
    law = with_ff(LAW, True, 0.5)
    a = an.cascade_analysis(with_ff(LAW, False, 0.5), 1.0)
    b = an.cascade_analysis(law, 1.0)
    np.testing.assert_array_equal(a.eigenvalues, b.eigenvalues)
    plain = summarize(run_pipeline(CFG, cascade=False, loci=False)).to_json()
    on = summarize(run_pipeline(loads_config(ff_text()), cascade=False, loci=False)).to_json()
    assert on["tilt_loop"] == plain["tilt_loop"] and on["yaw_loop"] == plain["yaw_loop"]
    assert on["design"].pop("acceleration_feedforward") is True
    assert on["design"] == plain["design"] and "acceleration_feedforward" not in plain["design"]


def test_off_is_the_papers_law_bit_for_bit():
    ref = figure8_reference(**EIGHT)
    rng = np.random.default_rng(6)
    law = with_ff(LAW, False)
    assert law == LAW  # the default law has no feedforward
    for _ in range(50):
        s = rng.normal(size=8)
        t = rng.uniform(0, 20)
        out = control_torques(s, ref(t), law)
        o = out.outer
        g = law.gains
        u2 = -g.k11 * s[5] - g.k10 * s[4] + g.k20 * (o.v_d - s[6])  # eq. (32), written out again
        assert out.u2 == u2
        on = control_torques(s, ref(t), with_ff(LAW))
        r = ref(t)
        extra = acceleration_feedforward(LAW.robot).torque(g, r.speed_dot, r.speed_ddot, r.theta_dot, r.theta_ddot)
        assert on.u2 == pytest.approx(u2 + extra, rel=1e-12, abs=1e-12)


# --------------------------------------------------------------------------- the figure-8 lag


def _lag(law, duration: float = 40.0) -> float:
    """max |d_v| over the last period (20 s) of the figure eight, starting on it (m)."""
    ref = figure8_reference(**EIGHT)
    r0 = ref(0.0)
    half = law.robot.b * r0.theta / (2 * law.robot.r)
    x0 = np.array([r0.pos[0], r0.pos[1], half, -half, 0.0, 0.0, r0.speed, r0.theta_dot])
    res = simulate(law=law, reference=ref, x0=x0, duration=duration, settings=CFG.simulation)
    assert res.metrics.fell_at is None
    dv = res.signals[:, SIGNAL_NAMES.index("d_v")]
    return float(np.max(np.abs(dv[res.t >= duration - 20.0])))


def _predicted_lag(law, feedforward: bool) -> float:
    """max |e_a| of the periodic response of the linear along-track model to the figure eight's speed.

    ``analysis.along_track_matrix`` (e_a, alpha, alpha', v - v_r), driven by -v_r' in the
    last row and, with the feedforward, by its torque N1 v_r' + N2 v_r'' through B: a
    straight-line model (no turning), summed over the speed's harmonics.
    """
    p, g, a0 = law.robot, law.gains, law.outer.a0
    M = an.along_track_matrix(p, g, a0)
    _, B = linearize(p)
    b = np.concatenate([[0.0], B[:, 0]])
    ff = acceleration_feedforward(p)
    n1, n2 = ff.torque(g, 1.0, 0.0, 0.0, 0.0), ff.torque(g, 0.0, 1.0, 0.0, 0.0)
    period = EIGHT["period"]
    w = 2 * math.pi / period
    n = 2048
    t = np.arange(n) * period / n
    ref = figure8_reference(**EIGHT)
    V = np.fft.rfft([ref(ti).speed for ti in t]) / n
    e = np.zeros(n)
    for k in range(1, 60):
        s = 1j * k * w
        rhs = -s * np.eye(4)[3] + (b * (n1 * s + n2 * s * s) if feedforward else 0.0)
        z = np.linalg.solve(s * np.eye(4) - M, rhs)
        e += 2.0 * np.real(z[0] * V[k] * np.exp(s * t))
    return float(np.max(np.abs(e)))


@pytest.mark.slow
def test_feedforward_removes_most_of_the_figure8_lag_as_predicted(random_robot):
    """The default robot and random ones, a0 = 0.5: the nonlinear lag with and without the
    feedforward against the linear along-track model's prediction (a straight-line model:
    the turns add what it cannot see, so the agreement is checked on the ratio)."""
    laws = [LAW, *random_design(random_robot, 5, 3)]
    checked = 0
    for law in laws:
        plain, ff = with_ff(law, False, 0.5), with_ff(law, True, 0.5)
        if max(an.along_track_eigenvalues(law.robot, law.gains, 0.5)[1].real) >= 0:
            continue
        lag0, lag1 = _lag(plain), _lag(ff)
        pred0, pred1 = _predicted_lag(plain, False), _predicted_lag(ff, True)
        # without it the lag is the inner loop's speed lag, as the linear model predicts
        assert lag0 == pytest.approx(pred0, rel=0.15), (law.robot, lag0, pred0)
        # with it: reduced by the predicted factor (to a fifth of it)
        assert lag1 < lag0
        assert lag1 / lag0 == pytest.approx(pred1 / pred0, rel=0.2), (law.robot, lag1 / lag0, pred1 / pred0)
        checked += 1
    assert checked >= 3


@pytest.mark.slow
def test_default_figure8_lag_with_the_papers_outer_law():
    """a0 = 0 (no linear along-track feedback): the lag at 20 s drops from ~0.2 m to under a tenth of it."""
    lag_paper = _lag(with_ff(LAW, False), duration=20.0)
    lag_ff = _lag(with_ff(LAW, True), duration=20.0)
    assert lag_paper > 0.15
    assert lag_ff < 0.1 * lag_paper


# --------------------------------------------------------------------------- engines, config, CLI


@pytest.mark.slow
def test_batch_engine_equals_the_single_run_with_the_feedforward():
    """Perturbed robots (the controller keeps the nominal feedforward, as a robust sample) on the figure eight."""
    rng = np.random.default_rng(8)
    base = with_ff(LAW, True, 0.5)
    laws = []
    for _ in range(3):
        p = base.robot
        robot = dataclasses.replace(p, m0=p.m0 * rng.uniform(0.7, 1.3), l=p.l * rng.uniform(0.8, 1.2))
        laws.append(dataclasses.replace(base, robot=robot))
    ref = figure8_reference(**EIGHT)
    r0 = ref(0.0)
    x0 = []
    for law in laws:
        half = law.robot.b * r0.theta / (2 * law.robot.r)
        x0.append([r0.pos[0], r0.pos[1], half, -half, 0.0, 0.0, r0.speed, r0.theta_dot])
    spec = ReferenceSpec(kind="figure8", options=tuple(EIGHT.items()))
    batch = simulate_batch(laws=laws, reference=spec, x0=np.array(x0), duration=20.0, settings=CFG.simulation)
    for i, law in enumerate(laws):
        single = simulate(law=law, reference=ref, x0=np.array(x0[i]), duration=20.0, settings=CFG.simulation)
        b, s = batch.metrics(i).as_dict(), single.metrics.as_dict()
        for key in ("max_tilt_deg", "rms_error", "final_error", "peak_torque"):
            assert b[key] == pytest.approx(s[key], rel=1e-6, abs=1e-6), key
        # and the feedforward does change the run
        plain = simulate(
            law=with_ff(law, False), reference=ref, x0=np.array(x0[i]), duration=20.0, settings=CFG.simulation
        )
        assert abs(plain.metrics.rms_error - s["rms_error"]) > 1e-3


def test_config_flag_the_law_and_what_keeps_it():
    cfg = loads_config(ff_text())
    assert cfg.controller.inner.acceleration_feedforward and not CFG.controller.inner.acceleration_feedforward
    law = law_from_config(cfg)
    assert law.acceleration_ff == acceleration_feedforward(cfg.robot) and LAW.acceleration_ff is None
    # a tuned candidate keeps it
    cand = Candidate(poles=(-3.0, -5.0, -7.0), yaw_k=8.0, outer=cfg.controller.outer)
    assert candidate_config(cfg, cand).controller.inner.acceleration_feedforward
    # a robust sample keeps the nominal robot's feedforward, as it keeps the gains
    unc = loads_config(ff_text() + '\n[uncertainty]\nsamples = 3\nm0 = "20%"\n')
    for sample in _laws(unc, np.array([[6.0], [10.0]])):
        assert sample.robot.m0 != unc.robot.m0 and sample.acceleration_ff == law.acceleration_ff


def test_config_errors_are_one_line(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(ff_text().replace("acceleration_feedforward = true", 'acceleration_feedforward = "yes"'))
    res = runner.invoke(app, ["validate", "--config", str(f)])
    assert res.exit_code == 2 and "controller.inner.acceleration_feedforward" in res.stderr
    assert res.stderr.count("\n") == 1


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler")
def test_c_export_runs_the_feedforward(tmp_path):
    """The exported C runs the feedforward too: in the firmware loop on a figure 8 (whose speed
    changes, so v_r' and v_r'' are not 0) its run equals the Python controller's."""
    from balbot_cli.export import CompiledController, render_c
    from balbot_cli.pipeline import simulate_scenario

    text = ff_text() + (
        "\n[firmware]\nsample_time = 0.005\ndelay = 0.0\n"
        '\n[scenarios.eight]\nreference = "figure8"\nsize = 2.0\nperiod = 20.0\nduration = 4.0\n'
        "initial = { x = 0.0, y = 0.0, theta = 0.7853981633974483, v = 0.8885765876316732 }\n"
    )
    f = tmp_path / "fw.toml"
    f.write_text(text)
    res = runner.invoke(app, ["export", "c", "--config", str(f), "--out", str(tmp_path / "c")])
    assert res.exit_code == 0, res.output
    assert "alpha_r" in (tmp_path / "c" / "balbot_controller.c").read_text()
    cfg = loads_config(text)
    c = CompiledController(render_c(cfg).files)
    a, b = simulate_scenario(cfg, "eight"), simulate_scenario(cfg, "eight", controller=c)
    assert np.allclose(a.states, b.states, rtol=0, atol=1e-9)
    off = simulate_scenario(loads_config(text.replace("acceleration_feedforward = true", "")), "eight")
    assert np.max(np.abs(off.states - a.states)) > 1e-3  # and the feedforward does change the run


@pytest.mark.slow
def test_firmware_loop_runs_it(tmp_path):
    """The sampled controller (simulate with [firmware]) uses the feedforward too."""
    text = ff_text() + (
        "\n[firmware]\nsample_time = 0.005\ndelay = 0.0\n"
        '\n[scenarios.eight]\nreference = "figure8"\nsize = 2.0\nperiod = 20.0\nduration = 30.0\n'
        "initial = { x = 0.0, y = 0.0, theta = 0.7853981633974483, v = 0.8885765876316732 }\n"
    )
    f = tmp_path / "fw.toml"
    f.write_text(text)
    res_ff = runner.invoke(app, ["simulate", "eight", "--config", str(f), "--json"])
    f.write_text(text.replace("acceleration_feedforward = true", "acceleration_feedforward = false"))
    res = runner.invoke(app, ["simulate", "eight", "--config", str(f), "--json"])
    assert res_ff.exit_code == 0 and res.exit_code == 0, (res_ff.output, res.output)
    m_ff, m = json.loads(res_ff.stdout), json.loads(res.stdout)
    assert m_ff["rms_error"] < 0.5 * m["rms_error"]
