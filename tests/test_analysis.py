"""Tests of balbot_cli.analysis: margins against textbook loops, eigenvalues and python-control."""

from __future__ import annotations

import dataclasses
import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from independent import (
    critical_delay_by_eigenvalues,
    eq31_state_space,
    gain_crossovers_and_phase_margin,
    on_the_boundary,
    zoh_delay_loop,
)

from balbot_cli import analysis as an
from balbot_cli.config import load_config
from balbot_cli.design import InnerGains, inner_loop_gains
from balbot_cli.model import linearize
from balbot_cli.pipeline import analyze_config, law_from_config, resolve_gains, tracking_speed


@pytest.fixture(scope="module")
def cfg():
    return load_config(None)


@pytest.fixture(scope="module")
def tilt(cfg):
    return an.tilt_loop(cfg.robot, resolve_gains(cfg))


@pytest.fixture(scope="module")
def tilt_m(tilt):
    return an.margins(tilt)


@pytest.fixture(scope="module")
def sampled(tilt):
    return an.sampled_loop(tilt, 0.01, 0.0)


@pytest.fixture(scope="module")
def sampled_delay(tilt):
    return an.sampled_loop(tilt, 0.01, 0.015)


@pytest.fixture(scope="module")
def full(cfg):
    return analyze_config(cfg, sample_time=0.01, delay=0.005)


def _cascade(cfg):
    """The cascade of a config about its tracking speed."""
    speed, heading, source = tracking_speed(cfg)
    return an.cascade_analysis(law_from_config(cfg), speed, heading, source=source)


def _max_re(loop, kappa):
    ev = np.linalg.eigvals(loop.closed(kappa))
    if loop.discrete:
        return float(np.max(np.abs(ev)) - 1.0)
    return float(np.max(ev.real))


# --------------------------------------------------------------------------- independent references
#
# Brute force from the public matrices only: L = C (zI - A)^-1 B (z = e^{jwTs}, or s = jw)
# by np.linalg.solve on the full state, crossings by scipy's brentq on that value, gain
# margins by an eigenvalue scan of A - kappa B C. Nothing here calls the module's
# frequency_response, margins helpers or polynomials.


def _ss_L(loop, w):
    """Brute-force L at frequencies w (rad/s) by solving the full-state resolvent."""
    w = np.atleast_1d(np.asarray(w, dtype=float))
    A, B, C = np.asarray(loop.A), np.asarray(loop.B), np.asarray(loop.C)
    n = A.shape[0]
    s = np.exp(1j * w * loop.dt) if loop.discrete else 1j * w
    x = np.linalg.solve(s[:, None, None] * np.eye(n) - A, np.broadcast_to(B.astype(complex), (w.size, n, 1)))
    return (C[None] @ x)[:, 0, 0]


def _ss_margins(loop, w_lo=1e-4, w_hi=1e5, n=200_001):
    """(crossovers, PM deg, delay margin s, peak |S| dB, peak |T| dB, disk margin) by brute force."""
    from scipy.optimize import brentq

    if loop.discrete:
        w_hi = min(w_hi, math.pi / loop.dt * (1 - 1e-9))
    w = np.logspace(math.log10(w_lo), math.log10(w_hi), n)
    L = _ss_L(loop, w)
    g = np.log(np.abs(L))
    wc = []
    for i in np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]:
        wc.append(brentq(lambda x: math.log(abs(_ss_L(loop, x)[0])), w[i], w[i + 1], xtol=1e-300, rtol=1e-14))
    wc = np.array(wc)
    Lc = _ss_L(loop, wc) if wc.size else np.zeros(0, complex)
    pm = np.degrees(np.angle(-Lc))
    taus = np.mod(np.angle(Lc) + math.pi, 2 * math.pi) / wc if wc.size else np.zeros(0)
    S, T = 1 / (1 + L), L / (1 + L)
    return (
        wc,
        float(np.min(np.abs(pm))) if wc.size else None,
        float(np.min(taus)) if wc.size else None,
        20 * math.log10(np.max(np.abs(S))),
        20 * math.log10(np.max(np.abs(T))),
        2 / float(np.max(np.abs(S - T))),
    )


def _eig_gain_margins(loop, lo=1e-4, hi=1e4):
    """(lower, upper) ends of the stable kappa interval around 1 by an eigenvalue scan + bisection."""

    def stable(k):
        ev = np.linalg.eigvals(np.asarray(loop.A) - k * np.asarray(loop.B) @ np.asarray(loop.C))
        return bool(np.max(np.abs(ev)) < 1) if loop.discrete else bool(np.max(ev.real) < 0)

    assert stable(1.0)

    def edge(a, b):  # stable at a, unstable at b
        for _ in range(100):
            m = math.sqrt(a * b)
            a, b = (m, b) if stable(m) else (a, m)
        return math.sqrt(a * b)

    up = next((k for k in np.geomspace(1.0, hi, 2001)[1:] if not stable(k)), None)
    down = next((k for k in np.geomspace(1.0, lo, 2001)[1:] if not stable(k)), None)
    return (
        None if down is None else edge(down * 10 ** (4 / 2000), down),
        None if up is None else edge(up / 10 ** (4 / 2000), up),
    )


# --------------------------------------------------------------------------- textbook loops


@pytest.mark.parametrize("k", [0.5, 8.0, 40.0])
def test_yaw_loop_is_k_over_s_textbook(k):
    m = an.margins(an.yaw_loop(k))
    assert m.stable
    assert m.gain_margin is None and m.gain_margin_lower is None  # no finite GM either way
    assert m.phase_margin_deg == pytest.approx(90.0, abs=1e-9)
    assert m.gain_crossover_rad_s == pytest.approx(k, rel=1e-12)
    assert m.delay_margin_s == pytest.approx(math.pi / (2 * k), rel=1e-10)
    assert m.disk_margin == pytest.approx(2.0, rel=1e-9)  # |S - T| = |(s-k)/(s+k)| = 1
    assert m.disk_gain_margin_db is None
    assert m.peak_sensitivity_db == pytest.approx(0.0, abs=1e-9)
    assert m.encirclements == 0 == m.open_loop_unstable_poles


@pytest.mark.parametrize(("a", "K"), [(1.0, 2.0), (3.0, 10.0), (0.5, 0.6)])
def test_first_order_unstable_plant_p_control(a, K):
    """L = K/(s - a): stable iff kappa K > a, so the lower GM is a/K at w = 0; PM = atan(w_c/a)."""
    loop = an.Loop(name="fo", description="K/(s-a)", A=[[a]], B=[[1.0]], C=[[K]])
    m = an.margins(loop)
    assert m.stable
    assert m.gain_margin is None
    assert m.gain_margin_lower == pytest.approx(a / K, rel=1e-10)
    assert m.phase_crossover_lower_rad_s == pytest.approx(0.0, abs=1e-12)
    wc = math.sqrt(K * K - a * a)
    assert m.gain_crossover_rad_s == pytest.approx(wc, rel=1e-9)
    pm = math.atan2(wc, a)
    assert m.phase_margin_deg == pytest.approx(math.degrees(pm), rel=1e-9)
    assert m.delay_margin_s == pytest.approx(pm / wc, rel=1e-9)
    assert m.open_loop_unstable_poles == 1 == m.encirclements


def test_second_order_loop_has_finite_upper_gm():
    """L = K / (s (s+1)(s+2)): upper GM = 6/K at w = sqrt(2) (Routh)."""
    K = 1.5
    A = np.array([[0, 1, 0], [0, 0, 1], [0, -2, -3]], float)
    loop = an.Loop(name="p3", description="", A=A, B=[[0], [0], [1]], C=[[K, 0, 0]])
    m = an.margins(loop)
    assert m.gain_margin == pytest.approx(6.0 / K, rel=1e-10)
    assert m.phase_crossover_rad_s == pytest.approx(math.sqrt(2), rel=1e-10)
    assert m.gain_margin_lower is None
    ref = control.stability_margins(loop.to_control())
    assert m.gain_margin == pytest.approx(ref[0], rel=1e-6)
    assert m.phase_margin_deg == pytest.approx(ref[1], rel=1e-6)


def test_unstable_closed_loop_has_no_margins_and_enc_counts_it():
    loop = an.Loop(name="x", description="", A=[[1.0]], B=[[1.0]], C=[[0.5]])  # pole at +0.5
    m = an.margins(loop)
    assert not m.stable and m.phase_margin_deg is None and m.gain_margin_lower_db is None
    # winding = P - Z = 1 - 1
    assert m.encirclements == 0


# --------------------------------------------------------------------------- tilt loop


def test_tilt_loop_matches_design(cfg, tilt):
    poles = an.closed_loop_poles(tilt)
    np.testing.assert_allclose(np.sort(poles.real), [-8, -6, -4], atol=1e-9)
    A, _ = linearize(cfg.robot)
    np.testing.assert_allclose(tilt.A, A)
    g = resolve_gains(cfg)
    assert g.k10 < 0 and g.k11 < 0 and g.k20 < 0


def test_tilt_gain_margins_put_a_pole_on_the_axis(tilt, tilt_m):
    m = tilt_m
    assert m.stable and m.open_loop_unstable_poles == 1
    assert m.gain_margin is None  # Routh: only a lower limit for this third-order loop
    k = m.gain_margin_lower
    assert 0 < k < 1 and m.gain_margin_lower_db == pytest.approx(20 * math.log10(k))
    ev = np.linalg.eigvals(tilt.closed(k))
    i = np.argmin(np.abs(ev.real))
    assert abs(ev[i].real) < 1e-8
    assert abs(abs(ev[i].imag) - m.phase_crossover_lower_rad_s) < 1e-7
    assert _max_re(tilt, k * 1.001) < 0 < _max_re(tilt, k * 0.999)


def test_tilt_lower_gm_matches_routh(cfg):
    """c3 s^3 + kappa P2 s^2 + (d1 + kappa Q1) s + kappa R0: Hurwitz P2 (d1 + kappa Q1) = c3 R0."""
    from balbot_cli.design import characteristic_coefficients

    g = resolve_gains(cfg)
    c = characteristic_coefficients(cfg.robot)
    P2, Q1, R0 = c.c1 * g.k11 + c.c2 * g.k20, c.c1 * g.k10, c.c0 * g.k20
    kappa = (c.c3 * R0 / P2 - c.d1) / Q1
    m = an.margins(an.tilt_loop(cfg.robot, g))
    assert m.gain_margin_lower == pytest.approx(kappa, rel=1e-10)


@pytest.mark.slow
def test_tilt_cross_check_python_control(tilt, tilt_m):
    gm, pm, _, wpc, wgc, _ = control.stability_margins(tilt.to_control())
    # python-control hands back the lower margin (ratio < 1) here (python-control GitHub #784, #947)
    assert gm == pytest.approx(tilt_m.gain_margin_lower, rel=1e-6)
    assert wpc == pytest.approx(tilt_m.phase_crossover_lower_rad_s, rel=1e-6)
    assert pm == pytest.approx(tilt_m.phase_margin_deg, rel=1e-6)
    assert wgc == pytest.approx(tilt_m.gain_crossover_rad_s, rel=1e-6)
    w = np.logspace(-3, 4, 20000)
    dm, _, dpm = control.disk_margins(tilt.to_control(), w)
    assert dm == pytest.approx(tilt_m.disk_margin, rel=1e-4)
    assert dpm == pytest.approx(tilt_m.disk_phase_margin_deg, rel=1e-4)
    L = an.frequency_response(tilt, w)
    ref = tilt.to_control()(1j * w)
    np.testing.assert_allclose(L, np.squeeze(ref), rtol=1e-9)


@pytest.mark.slow
def test_peak_sensitivities_against_dense_grid(tilt, tilt_m):
    w = np.logspace(-3, 4, 200001)
    L = an.frequency_response(tilt, w)
    S, T = np.abs(1 / (1 + L)), np.abs(L / (1 + L))
    assert tilt_m.peak_sensitivity_db == pytest.approx(20 * np.log10(S.max()), abs=1e-6)
    assert tilt_m.peak_complementary_db == pytest.approx(20 * np.log10(T.max()), abs=1e-6)
    assert tilt_m.peak_sensitivity_db >= 20 * np.log10(S.max()) - 1e-9


def test_delay_margin_is_marginal(tilt, tilt_m):
    tau, wc = tilt_m.delay_margin_s, tilt_m.delay_crossover_rad_s
    Lc = an.frequency_response(tilt, wc) * np.exp(-1j * wc * tau)
    assert abs(Lc + 1) < 1e-9
    # a high-order Pade closed loop has a pole near the imaginary axis at that delay
    sysL = tilt.to_control()

    def max_re(t):
        num, den = control.pade(t, 8)
        cl = control.feedback(sysL * control.tf(num, den), 1)
        return float(np.max(cl.poles().real))

    assert abs(max_re(tau)) < 1e-3
    assert max_re(0.97 * tau) < 0 < max_re(1.03 * tau)


@pytest.mark.slow
@pytest.mark.parametrize("which", ["tilt", "sampled", "sampled_delay"])
def test_encirclements_match_unstable_open_loop_poles(request, which):
    loop = request.getfixturevalue(which)
    nc = an.nyquist_curve(loop)
    assert nc.encirclements == an.margins(loop).open_loop_unstable_poles == 1


def test_encirclements_count_unstable_closed_loop(tilt):
    """At kappa = 0.3 (below the lower GM) a pair is unstable: winding = P - Z = 1 - 2."""
    scaled = an.Loop(name="s", description="", A=tilt.A, B=tilt.B, C=0.3 * np.asarray(tilt.C))
    assert an.nyquist_curve(scaled).encirclements == -1
    ref = control.nyquist_response(scaled.to_control(), warn_encirclements=False, warn_nyquist=False)
    assert -ref.count == -1  # python-control counts clockwise


# --------------------------------------------------------------------------- sampled loops


def test_sampled_yaw_loop_textbook():
    """theta'[k+1] = (1 - kappa k Ts) theta'[k]: pole 1 - k Ts, upper GM 2/(k Ts) at z = -1."""
    k, Ts = 8.0, 0.01
    la = an.analyze_loop(an.sampled_loop(an.yaw_loop(k), Ts))
    assert la.poles[0] == pytest.approx(1 - k * Ts)
    assert la.margins.gain_margin == pytest.approx(2 / (k * Ts), rel=1e-10)
    assert la.margins.phase_crossover_rad_s == pytest.approx(math.pi / Ts)
    # ZOH adds half a sample of delay: the delay margin shrinks by about Ts/2
    assert la.margins.delay_margin_s == pytest.approx(math.pi / (2 * k) - Ts / 2, abs=2e-3)


def test_sampled_uses_control_c2d(tilt, sampled):
    ref = control.c2d(tilt.to_control(), 0.01, method="zoh")
    np.testing.assert_allclose(sampled.A, ref.A, atol=1e-12)
    np.testing.assert_allclose(sampled.B, ref.B, atol=1e-12)
    assert sampled.dt == 0.01


def test_sampled_gain_margins_put_a_pole_on_the_unit_circle(cfg, tilt, sampled_delay):
    m = an.margins(sampled_delay)
    assert m.stable and m.gain_margin is not None and m.gain_margin_lower is not None
    for k in (m.gain_margin, m.gain_margin_lower):
        ev = np.linalg.eigvals(sampled_delay.closed(k))
        assert np.min(np.abs(np.abs(ev) - 1.0)) < 1e-8
        assert _max_re(sampled_delay, k) == pytest.approx(0.0, abs=1e-8)
    assert _max_re(sampled_delay, m.gain_margin * 1.001) > 0 > _max_re(sampled_delay, m.gain_margin * 0.999)
    # the delay margin of the sampled loop: the exact critical delay, by the
    # eigenvalues of the loop rebuilt independently with the delay, and a pole on the circle there
    w, tau = m.delay_crossover_rad_s, m.delay_margin_s
    A, B = eq31_state_space(cfg.robot)
    K = np.asarray(tilt.C)
    assert tau == pytest.approx(critical_delay_by_eigenvalues(A, B, K, 0.01, 0.015, tau), rel=1e-9)
    assert abs(on_the_boundary(A, B, K, 0.01, 0.015 + tau, w)) < 1e-9
    # L(e^{jwTs}) e^{-jw tau} = -1, the phase estimate, is only exact for whole samples: here it is
    # optimistic by 13 us (up to 0.44 ms on other loops)
    est = min(
        np.mod(np.angle(an.frequency_response(sampled_delay, m.gain_crossovers_rad_s)) + math.pi, 2 * math.pi)
        / m.gain_crossovers_rad_s
    )
    assert 0 < est - tau < 0.01
    # whole-sample delays: adding round(tau/Ts) samples keeps the loop stable only below tau
    n_ok = math.floor(tau / 0.01)
    ok = an.sampled_loop(tilt, 0.01, 0.015 + n_ok * 0.01)
    bad = an.sampled_loop(tilt, 0.01, 0.015 + (n_ok + 1) * 0.01)
    assert _max_re(ok, 1.0) < 0 < _max_re(bad, 1.0)


@pytest.mark.slow
def test_fractional_delay_is_continuous_in_the_delay(tilt):
    """The exact split-hold model for n Ts + f tends to the whole-sample models as f -> 0, Ts."""
    Ts = 0.01
    at1 = np.sort_complex(an.closed_loop_poles(an.sampled_loop(tilt, Ts, Ts)))
    near_above = an.closed_loop_poles(an.sampled_loop(tilt, Ts, Ts * (1 + 1e-7)))
    near_below = an.closed_loop_poles(an.sampled_loop(tilt, Ts, Ts * (1 - 1e-7)))
    for p in (near_above, near_below):
        big = np.sort_complex(p[np.abs(p) > 1e-3])
        np.testing.assert_allclose(big, at1[np.abs(at1) > 1e-3], atol=1e-5)
    m_a = an.margins(an.sampled_loop(tilt, Ts, 0.5 * Ts))
    m_b = an.margins(an.sampled_loop(tilt, Ts, 0.5 * Ts + 1e-9))
    assert m_a.phase_margin_deg == pytest.approx(m_b.phase_margin_deg, abs=1e-5)


def test_sampled_tends_to_continuous(tilt, tilt_m):
    Ts = 1e-4
    m = an.margins(an.sampled_loop(tilt, Ts))
    assert m.phase_margin_deg == pytest.approx(tilt_m.phase_margin_deg, abs=0.1)
    assert m.gain_margin_lower == pytest.approx(tilt_m.gain_margin_lower, rel=1e-2)
    assert m.gain_margin is not None and m.gain_margin > 100  # the upper GM -> infinity
    # the ZOH is half a sample of delay: DM -> DM_cont - Ts/2, PM -> PM_cont - w_c Ts/2
    # (the old polynomial method gave 34.49 ms here, at a false crossover with |L| = 0.457)
    assert m.delay_margin_s == pytest.approx(tilt_m.delay_margin_s - Ts / 2, abs=1e-7)
    wc = tilt_m.gain_crossover_rad_s
    assert m.phase_margin_deg == pytest.approx(tilt_m.phase_margin_deg - math.degrees(wc * Ts / 2), abs=1e-3)
    assert m.gain_crossover_rad_s == pytest.approx(wc, rel=1e-6)
    assert m.encirclements == m.open_loop_unstable_poles == 1


@pytest.mark.slow
@pytest.mark.parametrize("Ts", [1e-5, 1e-6, 1e-8])
def test_very_fast_sampling_gives_the_continuous_margins(tilt, tilt_m, Ts):
    """Delta-operator evaluation: exact however short Ts (1e-5: lower GM was lost, 2 encirclements;
    1e-6: PM 0.14 deg, disk 0.017, -16 encirclements with the polynomial method)."""
    m = an.margins(an.sampled_loop(tilt, Ts))
    c = tilt_m
    assert m.stable and m.encirclements == m.open_loop_unstable_poles == 1
    assert m.phase_margin_deg == pytest.approx(c.phase_margin_deg, abs=1e3 * Ts)
    assert m.delay_margin_s == pytest.approx(c.delay_margin_s - Ts / 2, abs=1e-9)
    assert m.gain_margin_lower == pytest.approx(c.gain_margin_lower, rel=1e2 * Ts)
    assert m.phase_crossover_lower_rad_s == pytest.approx(c.phase_crossover_lower_rad_s, rel=1e2 * Ts)
    assert m.disk_margin == pytest.approx(c.disk_margin, rel=1e2 * Ts)
    assert m.peak_sensitivity_db == pytest.approx(c.peak_sensitivity_db, abs=1e3 * Ts)
    assert m.peak_complementary_db == pytest.approx(c.peak_complementary_db, abs=1e3 * Ts)
    assert m.gain_margin is not None and m.gain_margin > 1 / (10 * Ts)  # the upper GM -> infinity
    assert len(m.gain_crossovers_rad_s) == 1
    # against the full-state brute force too
    wc, pm, dm, s_db, t_db, disk = _ss_margins(an.sampled_loop(tilt, Ts))
    np.testing.assert_allclose(m.gain_crossovers_rad_s, wc, rtol=1e-7)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-6)
    assert m.delay_margin_s == pytest.approx(dm, rel=1e-6)
    assert m.peak_sensitivity_db == pytest.approx(s_db, abs=1e-4)
    assert m.peak_complementary_db == pytest.approx(t_db, abs=1e-4)
    assert m.disk_margin == pytest.approx(disk, rel=1e-4)


_POLE_SETS = [
    (-4, -6, -8),
    (-1, -2, -3),
    (-0.5 + 10j, -0.5 - 10j, -8),
    (-2 + 3j, -2 - 3j, -20),
    (-30, -40, -50),
    (-0.2, -0.3, -60),
    (-5 + 0.5j, -5 - 0.5j, -1),
]


@pytest.mark.slow
@pytest.mark.parametrize("poles", _POLE_SETS, ids=lambda p: ",".join(f"{complex(x):g}" for x in p))
@pytest.mark.parametrize(("Ts", "delay"), [(0.002, 0.003), (1e-4, 0.0), (5e-4, 1e-3), (0.01, 0.015)])
def test_sampled_margins_match_state_space_brute_force(cfg, poles, Ts, delay):
    loop = an.sampled_loop(an.tilt_loop(cfg.robot, inner_loop_gains(cfg.robot, list(poles))), Ts, delay)
    m = an.margins(loop)
    A, BC = np.asarray(loop.A), np.asarray(loop.B) @ np.asarray(loop.C)
    P = int(np.sum(np.abs(np.linalg.eigvals(A)) > 1))
    Z = int(np.sum(np.abs(np.linalg.eigvals(A - BC)) > 1))
    assert m.stable == (Z == 0) and m.open_loop_unstable_poles == P and m.encirclements == P - Z
    if not m.stable:  # e.g. fast poles with 1.5 samples of delay: no margins at all
        assert m.phase_margin_deg is None and m.gain_margin_lower is None and m.disk_margin is None
        return
    wc, pm, dm, s_db, t_db, disk = _ss_margins(loop)
    # every reported gain crossover is one on the state space, and none is missing
    np.testing.assert_allclose(np.abs(_ss_L(loop, m.gain_crossovers_rad_s)), 1.0, atol=1e-6)
    np.testing.assert_allclose(np.sort(m.gain_crossovers_rad_s), np.sort(wc), rtol=1e-7)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-6)
    assert m.peak_sensitivity_db == pytest.approx(s_db, abs=1e-4)
    assert m.peak_complementary_db == pytest.approx(t_db, abs=1e-4)
    assert m.disk_margin == pytest.approx(disk, rel=1e-4)
    _check_critical_delay(cfg, list(poles), Ts, delay, m, dm)
    lo, up = _eig_gain_margins(loop)
    assert (m.gain_margin_lower is None) == (lo is None) and (m.gain_margin is None) == (up is None)
    if lo is not None:
        assert m.gain_margin_lower == pytest.approx(lo, rel=1e-7)
    if up is not None:
        assert m.gain_margin == pytest.approx(up, rel=1e-7)


def _check_critical_delay(cfg, poles, Ts, delay, m, estimate):
    """The sampled delay margin is the exact critical delay (independent ZOH loops, python-control)."""
    A, B = eq31_state_space(cfg.robot)
    K = inner_loop_gains(cfg.robot, poles).as_array()
    tau, w = m.delay_margin_s, m.delay_crossover_rad_s
    assert abs(on_the_boundary(A, B, K, Ts, delay + tau, w)) < 1e-7
    assert abs(tau - estimate) < Ts  # the phase estimate is exact at whole samples: within one
    if tau < 40 * Ts:  # one state per sample of delay
        assert tau == pytest.approx(critical_delay_by_eigenvalues(A, B, K, Ts, delay, tau), rel=1e-8)


@pytest.mark.slow
def test_slow_poles_with_fractional_delay_repro(cfg):
    """Poles -0.2, -0.3, -60 at Ts = 2 ms with a 3 ms delay: PM 74.9 deg (was 33.2 deg from a
    false crossover at 0.055 rad/s where |L| = 1.76)."""
    g = inner_loop_gains(cfg.robot, [-0.2, -0.3, -60])
    loop = an.sampled_loop(an.tilt_loop(cfg.robot, g), 0.002, 0.003)
    m = an.margins(loop)
    wc, pm, dm, *_ = _ss_margins(loop)
    np.testing.assert_allclose(m.gain_crossovers_rad_s, wc, rtol=1e-7)
    # the same loop built independently (ZOH + fractional delay from expm, python-control's evalfr)
    A, B = eq31_state_space(cfg.robot)
    wc_ref, pm_ref = gain_crossovers_and_phase_margin(zoh_delay_loop(A, B, g.as_array(), 0.002, 0.003))
    np.testing.assert_allclose(m.gain_crossovers_rad_s, wc_ref, rtol=1e-9)  # both brentq-refined
    assert pm == pytest.approx(pm_ref, abs=1e-6)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-6)
    _check_critical_delay(cfg, [-0.2, -0.3, -60], 0.002, 0.003, m, dm)
    assert np.all(m.gain_crossovers_rad_s > 1.0)  # no crossover near 0.055 rad/s
    np.testing.assert_allclose(np.abs(_ss_L(loop, m.gain_crossovers_rad_s)), 1.0, atol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("Ts", [1e-6, 1e-4, 0.01, 0.1, 0.5, 1.0])
@pytest.mark.parametrize("frac", [0.0, 0.5, 2.5])
def test_nyquist_count_is_p_minus_z(tilt, Ts, frac):
    """The winding number equals P - Z from eigenvalues, stable or not (fast and slow sampling)."""
    loop = an.sampled_loop(tilt, Ts, frac * Ts)
    A, BC = np.asarray(loop.A), np.asarray(loop.B) @ np.asarray(loop.C)
    P = int(np.sum(np.abs(np.linalg.eigvals(A)) > 1))
    Z = int(np.sum(np.abs(np.linalg.eigvals(A - BC)) > 1))
    assert an.nyquist_curve(loop).encirclements == P - Z
    m = an.margins(loop)
    assert m.stable == (Z == 0) and m.open_loop_unstable_poles == P


def test_frequency_response_matches_full_state_solve(tilt):
    for Ts, delay in ((1e-6, 0.0), (1e-3, 2.5e-3), (0.01, 0.015)):
        loop = an.sampled_loop(tilt, Ts, delay)
        w = np.logspace(-2, math.log10(math.pi / Ts) - 1e-9, 3001)
        np.testing.assert_allclose(an.frequency_response(loop, w), _ss_L(loop, w), rtol=1e-7)


def test_long_sample_time_is_a_config_error(cfg, tilt):
    from balbot_cli.errors import ConfigError

    with pytest.raises(ConfigError, match=r"sample time 100 s is too long for the tilt loop"):
        an.sampled_loop(tilt, 100.0)
    with pytest.raises(ConfigError, match=r"sample time 100 s"):
        analyze_config(cfg, sample_time=100.0, cascade=False)
    with pytest.raises(ConfigError, match=r"grows by"):
        an.sampled_loop(tilt, 3.0)  # exp(8 x 3) = 2.6e10 within one sample: refused
    assert an.margins(an.sampled_loop(tilt, 2.0)).stable is False  # allowed, and unstable
    # a stable plant (the yaw integrator) may be sampled slowly
    assert an.margins(an.sampled_loop(an.yaw_loop(1e-3), 100.0)).stable


def test_absurd_sample_times_and_delays_are_refused(tilt):
    from balbot_cli.errors import ConfigError

    with pytest.raises(ConfigError, match="fastest time constant"):
        an.sampled_loop(tilt, 1e-14)
    with pytest.raises(ConfigError, match="samples"):
        an.sampled_loop(tilt, 1e-4, 0.05)  # 500 delay states
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ConfigError):
            an.sampled_loop(tilt, bad)
    with pytest.raises(ConfigError):
        an.sampled_loop(tilt, 0.01, -0.001)
    an.sampled_loop(tilt, 1e-4, 0.02)  # 200 delay states: fine


# --------------------------------------------------------------------------- root loci


@pytest.mark.slow
def test_root_locus_crossings_agree_with_gain_margins(cfg, full, tilt_m):
    loci = {rl.name: rl for rl in full.loci}
    rl = loci["tilt"]
    assert rl.lower is not None and rl.upper is None
    assert rl.lower.kappa == pytest.approx(tilt_m.gain_margin_lower, rel=1e-12)
    assert 1.0 in rl.gains and rl.lower.kappa in rl.gains
    # pinned, log-spaced gains that straddle the crossing
    assert rl.gains[0] <= 1e-2 and rl.gains[-1] >= 1e2
    i = int(np.nonzero(rl.gains == rl.lower.kappa)[0][0])
    assert np.max(rl.loci[i - 1].real) > 0 > np.max(rl.loci[i + 1].real)
    assert np.min(np.abs(rl.loci[i].real)) < 1e-7
    np.testing.assert_allclose(np.sort(rl.loci[rl.gains == 1.0][0].real), [-8, -6, -4], atol=1e-8)
    # the single-gain loci: crossings are gain margins of those loops
    for name in ("k10", "k11", "k20"):
        r = loci[name]
        m = an.margins(an.tilt_gain_loop(cfg.robot, full.gains, name))
        assert (r.lower.kappa if r.lower else None) == (
            pytest.approx(m.gain_margin_lower) if m.gain_margin_lower else None
        )
        assert (r.upper.kappa if r.upper else None) == (pytest.approx(m.gain_margin) if m.gain_margin else None)
        A, B = linearize(cfg.robot)
        for b in r.crossings:
            K = full.gains.as_array().copy()
            K[("k10", "k11", "k20").index(name)] *= b.kappa
            ev = np.linalg.eigvals(A - B @ K[None, :])
            assert np.min(np.abs(ev.real)) < 1e-7
    assert loci["k20"].upper is not None  # too much velocity gain destabilises
    assert loci["yaw"].crossings == ()


def test_root_locus_matches_eigenvalues(tilt):
    g = np.array([0.1, 0.5, 1.0, 3.0])
    rl = an.root_locus(tilt, gains=g)
    for kappa, row in zip(g, rl.loci, strict=True):
        ev = np.linalg.eigvals(tilt.closed(kappa))
        np.testing.assert_allclose(np.sort_complex(row), np.sort_complex(ev), atol=1e-8)


@pytest.mark.slow
@settings(max_examples=15, deadline=None)
@given(
    p1=st.floats(1.0, 10.0),
    p2=st.floats(1.0, 10.0),
    p3=st.floats(1.0, 10.0),
)
def test_property_gain_margins_are_boundaries(p1, p2, p3):
    params = load_config(None).robot
    g = inner_loop_gains(params, (-p1, -p2 - 0.01, -p3 - 0.02))
    loop = an.tilt_loop(params, g)
    m = an.margins(loop)
    assert m.stable and m.encirclements == m.open_loop_unstable_poles == 1
    for k in (m.gain_margin, m.gain_margin_lower):
        if k is not None:
            assert abs(_max_re(loop, k)) < 1e-7 * max(1.0, float(np.max(np.abs(np.linalg.eigvals(loop.closed(k))))))
    if m.delay_margin_s is not None:
        w = m.delay_crossover_rad_s
        assert abs(an.frequency_response(loop, w) * np.exp(-1j * w * m.delay_margin_s) + 1) < 1e-8


# --------------------------------------------------------------------------- cascade


def test_cascade_eigenvalues_hand_derived(cfg, full):
    c = full.cascade
    assert c.available
    o = cfg.controller.outer
    k = cfg.controller.yaw.k
    v = c.speed
    assert v == 1.0  # the line scenario's speed (analysis.v0 = 0)
    # kinematics: e_c' = v e_th, e_th' = -a2 (2/(pi d0)) e_c - a3 e_th
    outer = np.roots([1.0, o.a3, o.a2 * 2 / (math.pi * o.d0) * v])
    expect = np.concatenate([[0.0], outer, [-4, -6, -8, -k]])
    np.testing.assert_allclose(np.sort(c.eigenvalues.real), np.sort(expect.real), atol=1e-5)
    # the along-track error: zero to first order, reported as marginal
    assert c.marginal.size == 1 and abs(c.marginal[0]) < 1e-4
    assert c.along_track_coupling < 1e-4
    assert np.sort(c.outer_poles.real)[0] == pytest.approx(np.min(outer.real), abs=1e-5)
    assert c.separation == pytest.approx(4.0 / np.max(-outer.real), rel=1e-4)


@pytest.mark.slow
def test_cascade_independent_of_heading_and_loops(cfg):
    a = an.cascade_analysis(law_from_config(cfg), 1.5, 0.0)
    b = an.cascade_analysis(law_from_config(cfg), 1.5, 2.1)
    np.testing.assert_allclose(np.sort_complex(a.eigenvalues), np.sort_complex(b.eigenvalues), atol=1e-5)
    u1, u2 = a.loops
    assert u1.loop.name == "cascade-u1" and u2.loop.name == "cascade-u2"
    tm = an.margins(an.tilt_loop(cfg.robot, resolve_gains(cfg)))
    # the outer loop does not enter u2 to first order: the cascade at u2 is the tilt loop
    assert u2.margins.gain_margin_lower == pytest.approx(tm.gain_margin_lower, rel=1e-6)
    assert u2.margins.phase_margin_deg == pytest.approx(tm.phase_margin_deg, rel=1e-6)
    assert u1.margins.stable and u1.margins.encirclements == u1.margins.open_loop_unstable_poles
    assert an.cascade_analysis(law_from_config(cfg), 0.0).available is False


def _with_yaw_k(cfg, k):
    yaw = dataclasses.replace(cfg.controller.yaw, k=k)
    return dataclasses.replace(cfg, controller=dataclasses.replace(cfg.controller, yaw=yaw))


@pytest.mark.parametrize("k", [5000.0, 1e9])
def test_cascade_marginal_mode_is_only_the_along_track_one(cfg, full, k):
    """A fast yaw pole must not make the well-damped modes "marginal" (k = 1e9 made -4, -6, -8
    marginal and the separation n/a; any k >~ 4000 made -0.397 marginal)."""
    c = _cascade(_with_yaw_k(cfg, k))
    o = cfg.controller.outer
    outer = np.roots([1.0, o.a3, o.a2 * 2 / (math.pi * o.d0) * c.speed])
    expect = np.concatenate([[0.0], outer, [-4, -6, -8, -k]])
    np.testing.assert_allclose(np.sort(c.eigenvalues.real), np.sort(expect.real), rtol=1e-5, atol=1e-5)
    assert c.marginal.size == 1 and abs(c.marginal[0]) < 1e-4
    assert c.separation == pytest.approx(4.0 / np.max(-outer.real), rel=1e-4)
    assert c.separation == pytest.approx(full.cascade.separation, rel=1e-6)
    assert "1 marginal" in c.reason


@pytest.mark.slow
def test_tiny_yaw_gain_is_stable_on_its_own_scale(cfg):
    """L = 1e-9 / s: stable (was UNSTABLE from an absolute tolerance), PM 90 deg at 1e-9 rad/s."""
    k = 1e-9
    m = an.margins(an.yaw_loop(k))
    assert m.stable and m.encirclements == m.open_loop_unstable_poles == 0
    assert m.phase_margin_deg == pytest.approx(90.0, abs=1e-9)
    assert m.gain_crossover_rad_s == pytest.approx(k, rel=1e-9)
    assert m.delay_margin_s == pytest.approx(math.pi / (2 * k), rel=1e-9)
    assert m.gain_margin is None and m.gain_margin_lower is None
    ms = an.margins(an.sampled_loop(an.yaw_loop(k), 0.01))
    assert ms.stable and ms.phase_margin_deg == pytest.approx(90.0, abs=1e-6)
    # the cascade broken at u1: no round-off crossover (it was PM 0.00 deg at 7.8e-19 rad/s)
    c = _cascade(_with_yaw_k(cfg, k))
    assert c.marginal.size == 1
    u1 = c.loops[0]
    assert u1.margins.stable
    wc, pm, dm, *_ = _ss_margins(u1.loop, w_lo=1e-14, w_hi=1e4, n=400_001)
    np.testing.assert_allclose(np.sort(u1.margins.gain_crossovers_rad_s), np.sort(wc), rtol=1e-7)
    assert u1.margins.phase_margin_deg == pytest.approx(pm, abs=1e-6) and pm > 45
    assert u1.margins.delay_margin_s == pytest.approx(dm, rel=1e-7)
    a = analyze_config(_with_yaw_k(cfg, k), cascade=False)
    assert a.yaw.margins.stable


# --------------------------------------------------------------------------- data


def test_results_are_frozen_and_read_only(full):
    with pytest.raises(dataclasses.FrozenInstanceError):
        full.tilt.margins.phase_margin_deg = 1.0  # type: ignore[misc]
    for arr in (full.tilt.poles, full.tilt.loop.A, full.loci[0].loci, full.cascade.eigenvalues):
        with pytest.raises(ValueError):
            arr[0] = 0  # type: ignore[index]


@pytest.mark.slow
def test_as_dict_keys_and_nulls(full):
    import json

    d = an.as_dict(full)
    text = json.dumps(d, allow_nan=False)
    assert set(d) >= {"tilt_loop", "yaw_loop", "cascade"}
    for key in ("tilt_loop", "yaw_loop", "cascade"):
        for m in (
            "gain_margin_db",
            "gain_margin_lower_db",
            "phase_margin_deg",
            "delay_margin_s",
            "disk_margin",
            "poles",
        ):
            assert m in d[key], (key, m)
    assert d["tilt_loop"]["gain_margin_db"] == "inf"  # infinite: "inf" (null is "does not exist")
    assert d["tilt_loop"]["phase_crossover_rad_s"] is None  # no crossover: null
    assert d["yaw_loop"]["gain_margin_lower_db"] == "-inf"
    assert d["tilt_loop"]["sampled"]["gain_margin_db"] > 0
    assert d["tilt_loop"]["poles"][0] == [pytest.approx(-8.0), 0.0]
    assert "Infinity" not in text and "NaN" not in text


def test_delay_without_sample_time_is_refused(cfg):
    with pytest.raises(ValueError, match="sample time"):
        analyze_config(cfg, delay=0.01, cascade=False)


def test_given_gains_override(cfg):
    g = InnerGains(k10=-30.0, k11=-4.0, k20=-3.0)
    a = analyze_config(cfg, gains=g, cascade=False)
    assert a.gains == g and a.cascade.available is False
