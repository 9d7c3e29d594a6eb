"""LQR design of the tilt/velocity law: against python-control, the Riccati equation and eq. (33)."""

from __future__ import annotations

import json
import re
import tomllib

import control
import numpy as np
import pytest
from typer.testing import CliRunner

from balbot_cli.cli.app import app
from balbot_cli.config import default_config_text, load_config, loads_config
from balbot_cli.design import LqrWeights, check_lqr_weights, closed_loop_poles, lqr_design
from balbot_cli.errors import DesignError
from balbot_cli.model import linearize
from balbot_cli.pipeline import design_of, resolve_gains

runner = CliRunner()
N_ROBOTS = 40


def random_weights(rng: np.random.Generator) -> LqrWeights:
    q = 10.0 ** rng.uniform(-2, 3, 3)
    if rng.random() < 0.2:
        q[rng.integers(0, 2)] = 0.0  # a zero weight on alpha or alpha' is allowed
    return check_lqr_weights(tuple(q), 10.0 ** rng.uniform(-3, 1))


def lqr_text(q="[100, 1, 10]", r="1") -> str:
    text = default_config_text()
    old = "poles = [-4.0, -6.0, -8.0]"
    assert old in text
    return text.replace(old, f"lqr = {{ q = {q}, r = {r} }}", 1)


def test_gains_equal_control_lqr_on_random_robots(random_robot):
    rng = np.random.default_rng(14)
    for _ in range(N_ROBOTS):
        robot, w = random_robot(rng), random_weights(rng)
        d = lqr_design(robot, w)
        A, B = linearize(robot)
        K, S, E = control.lqr(A, B, np.diag(w.q), np.array([[w.r]]))
        K = np.asarray(K)[0]
        # the state-feedback row on [alpha, alpha', v] is [k10, k11, k20] (eq. 32)
        np.testing.assert_allclose([d.gains.k10, d.gains.k11, d.gains.k20], K, rtol=1e-7, atol=1e-9 * np.abs(K).max())
        np.testing.assert_allclose(d.riccati, S, rtol=1e-7, atol=1e-9 * np.abs(S).max())
        np.testing.assert_allclose(np.sort_complex(d.poles), np.sort_complex(np.asarray(E)), rtol=1e-6)


def test_riccati_residual_and_closed_loop_stability(random_robot):
    rng = np.random.default_rng(15)
    for _ in range(N_ROBOTS):
        robot, w = random_robot(rng), random_weights(rng)
        d = lqr_design(robot, w)
        A, B = linearize(robot)
        P, Q = d.riccati, np.diag(w.q)
        res = A.T @ P + P @ A - P @ B @ B.T @ P / w.r + Q
        scale = max(1.0, np.abs(Q).max(), np.abs(A.T @ P).max())
        assert np.abs(res).max() / scale < 1e-9
        assert d.residual < 1e-9
        # P is symmetric positive definite (q_v > 0 makes the pair detectable)
        np.testing.assert_allclose(P, P.T, rtol=1e-9, atol=1e-12 * np.abs(P).max())
        assert np.all(np.linalg.eigvalsh(0.5 * (P + P.T)) > 0)
        # the law of eq. (32) with these gains: the roots of eq. (33) are the LQR poles, all stable
        poles = closed_loop_poles(robot, d.gains)
        assert np.all(np.real(poles) < 0)
        np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(d.poles), rtol=1e-6)


def test_cost_matches_simulated_integral():
    """J = x0^T P x0 for the regulator: the defining property of P, by integrating the cost."""
    from scipy.integrate import solve_ivp

    cfg = load_config(None)
    w = check_lqr_weights((100.0, 1.0, 10.0), 1.0)
    d = lqr_design(cfg.robot, w)
    A, B = linearize(cfg.robot)
    K = np.array([[d.gains.k10, d.gains.k11, d.gains.k20]])
    Acl = A - B @ K
    Q = np.diag(w.q) + K.T @ K * w.r

    def f(t, z):
        x = z[:3]
        return np.concatenate([Acl @ x, [x @ Q @ x]])

    x0 = np.array([0.05, -0.1, 0.3])
    sol = solve_ivp(f, (0, 30), np.concatenate([x0, [0.0]]), rtol=1e-11, atol=1e-13)
    assert sol.y[3, -1] == pytest.approx(x0 @ d.riccati @ x0, rel=1e-7)


@pytest.mark.parametrize(
    ("q", "r", "needle"),
    [
        ((1.0, 1.0), 1.0, "three state weights"),
        ((1.0, -1.0, 1.0), 1.0, ">= 0"),
        ((1.0, 1.0, 0.0), 1.0, "q_v must be > 0"),
        ((1.0, 1.0, 1.0), 0.0, "r (the weight on u2) must be > 0"),
        ((1.0, float("inf"), 1.0), 1.0, "finite"),
    ],
)
def test_bad_weights(q, r, needle):
    with pytest.raises(ValueError, match=re.escape(needle)):
        check_lqr_weights(q, r)


def test_unsolvable_riccati_is_a_design_error():
    cfg = load_config(None)
    # weights chosen outside check_lqr_weights: q_v = 0 leaves the integrator v undetectable
    with pytest.raises(DesignError, match=r"no stabilising|does not stabilise"):
        lqr_design(cfg.robot, LqrWeights(q=(1.0, 1.0, 0.0), r=1.0))


# --------------------------------------------------------------------------- config and CLI


def test_config_lqr_table_resolves_to_the_lqr_gains():
    cfg = loads_config(lqr_text())
    assert cfg.controller.inner.lqr == LqrWeights(q=(100.0, 1.0, 10.0), r=1.0)
    g = resolve_gains(cfg)
    assert g == lqr_design(cfg.robot, cfg.controller.inner.lqr).gains
    d = design_of(cfg)
    assert d.lqr == cfg.controller.inner.lqr and d.requested is None and d.gains == g


@pytest.mark.parametrize(
    ("q", "r", "pattern"),
    [
        ("[1, 2]", "1", r"controller\.inner\.lqr\.q = \[1, 2\]: expected three numbers"),
        ("[1, 2, 0]", "1", r"controller\.inner\.lqr\.q = \[1, 2, 0\]: q_v must be > 0"),
        ("[1, 2, 3]", "-1", r"controller\.inner\.lqr\.r = -1: r \(the weight on u2\) must be > 0"),
        ("[1, true, 3]", "1", r"controller\.inner\.lqr\.q = .*expected three numbers"),
    ],
)
def test_config_lqr_errors(q, r, pattern):
    with pytest.raises(Exception, match=pattern):
        loads_config(lqr_text(q, r))


def test_config_lqr_with_poles_or_gains_is_refused():
    both = lqr_text().replace("lqr = {", "poles = [-4.0, -6.0, -8.0]\nlqr = {", 1)
    with pytest.raises(Exception, match="give one of poles, k10, k11, k20 or lqr, not both poles and lqr"):
        loads_config(both)
    gains = lqr_text().replace("lqr = {", "k10 = -1.0\nlqr = {", 1)
    with pytest.raises(Exception, match="not both lqr and k10, k11, k20"):
        loads_config(gains)
    with pytest.raises(Exception, match=r"lqr\.s: unknown key"):
        loads_config(lqr_text("[1, 2, 3]", "1, s = 2"))


def test_design_lqr_cli_text_and_json():
    res = runner.invoke(app, ["design", "--lqr", "100,1,10", "--r", "1"])
    assert res.exit_code == 0, res.output
    assert "LQR on eq. (31), q = [100, 1, 10], r = 1" in res.output
    assert "tilt/velocity poles" in res.output and "separation:" in res.output
    js = json.loads(runner.invoke(app, ["design", "--lqr", "100,1,10", "--r", "1", "--json"]).stdout)
    cfg = load_config(None)
    A, B = linearize(cfg.robot)
    K = np.asarray(control.lqr(A, B, np.diag([100.0, 1.0, 10.0]), 1.0)[0])[0]
    np.testing.assert_allclose([js["k10"], js["k11"], js["k20"]], K, rtol=1e-8)
    assert js["lqr"]["q"] == [100.0, 1.0, 10.0] and js["lqr"]["riccati_residual"] < 1e-9
    achieved = np.array([complex(a, b) for a, b in js["poles"]])
    assert np.all(achieved.real < 0)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--lqr", "1,2,3"], "needs --r"),
        (["--r", "1"], "needs --lqr"),
        (["--lqr", "1,x,3", "--r", "1"], "item 2 ('x') is not a number"),
        (["--lqr", "1,2,3", "--r", "0"], "--r 0.0: r (the weight on u2) must be > 0"),
        (["--lqr", "1,2,3", "--r", "1", "--poles", "-4,-6,-8"], "give --poles or --lqr, not both"),
    ],
)
def test_design_lqr_bad_input_is_one_line(args, needle):
    res = runner.invoke(app, ["design", *args])
    assert res.exit_code == 2
    err = res.stderr.strip()
    assert err.startswith("balbot: error: ") and needle in err and "\n" not in err


def test_design_lqr_write_round_trip(tmp_path):
    f = tmp_path / "robot.toml"
    f.write_text(default_config_text(), encoding="utf-8")
    res = runner.invoke(app, ["design", "--lqr", "100,1,10", "--r", "1", "--write", str(f)])
    assert res.exit_code == 0, res.output
    text = f.read_text(encoding="utf-8")
    inner = tomllib.loads(text)["controller"]["inner"]
    assert "poles" not in inner and set(inner) == {"k10", "k11", "k20"}
    assert "by LQR q = [100, 1, 10], r = 1" in text
    assert "# Tilt/velocity law u2" in text  # comments kept
    cfg = load_config(f)
    assert resolve_gains(cfg) == lqr_design(cfg.robot, check_lqr_weights((100, 1, 10), 1)).gains
    # a config holding lqr = {...} is rewritten to gains too
    g = tmp_path / "lqr.toml"
    g.write_text(lqr_text(), encoding="utf-8")
    res = runner.invoke(app, ["design", "--write", str(g)])
    assert res.exit_code == 0, res.output
    assert set(tomllib.loads(g.read_text(encoding="utf-8"))["controller"]["inner"]) == {"k10", "k11", "k20"}
    assert resolve_gains(load_config(g)) == resolve_gains(loads_config(lqr_text()))
