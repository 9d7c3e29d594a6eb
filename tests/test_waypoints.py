"""The waypoint reference: its tables, its one formula, and runs through it on both engines.

- The factored form of :func:`~balbot_cli.reference.waypoint_raw` is checked against
  eqs. (14)-(16) and their derivatives evaluated in 50-digit arithmetic (mpmath) on the
  same polynomials, up to a microsecond from a stop, where double-precision eqs.
  (14)-(16) cancel catastrophically.
- The path is C2 at every knot, passes through its waypoints, and lands on and leaves
  every stop with zero velocity and zero acceleration (the speed's rate v_r' is
  continuous: no step of the acceleration feedforward at a stop).
- Random paths with stops, turns and reversals finish within the evaluation budget on
  the scipy and the compiled engine, and agree with each other; a run that exhausts its
  budget stops with one line naming the scenario and the time (exit 3).
"""

from __future__ import annotations

import csv
import io
import math
import re
from pathlib import Path

import mpmath
import numpy as np
import pytest
from cli_run import one_line_error, run, write
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.config import load_config
from balbot_cli.errors import EXIT_NUMERICAL, SimulationError
from balbot_cli.pipeline.from_config import law_from_config
from balbot_cli.reference import REST_SPEED, WaypointError, waypoint_path, waypoints_reference
from balbot_cli.simulation import SimulationSettings, simulate
from balbot_cli.simulation.batch import ReferenceSpec
from balbot_cli.simulation.settings import evaluation_budget

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = (ROOT / "examples" / "robot.toml").read_text(encoding="utf-8")
HANG = [(0, 0, 0), (2, 1, 0), (4, 2, 1), (6, 2, 1), (8, 3, 1), (10, 4, 1)]
"""A stop after a turn: hung both engines (millions of evaluations) before the factored
heading terms (a reported path)."""
runner = CliRunner()


def random_path(rng: np.random.Generator, n_moves: int = 3) -> list[tuple[float, float, float]]:
    """Timed waypoints with moves (2-4 points, turning up to 60 degrees per point), stops
    (a repeated point, 0.5-3 s) and reversals (a stop, then back the way it came)."""
    t, x, y = 0.0, 0.0, 0.0
    heading = rng.uniform(-math.pi, math.pi)
    pts = [(t, x, y)]
    for _ in range(n_moves):
        for _ in range(int(rng.integers(1, 4))):
            heading += rng.uniform(-1.0, 1.0)
            step = rng.uniform(0.2, 1.5)
            t += step / rng.uniform(0.3, 1.2)
            x, y = x + step * math.cos(heading), y + step * math.sin(heading)
            pts.append((t, x, y))
        kind = rng.choice(["stop", "reverse", "go"])
        if kind in ("stop", "reverse"):
            t += rng.uniform(0.5, 3.0)
            pts.append((t, x, y))
            heading += math.pi if kind == "reverse" else rng.uniform(-math.pi, math.pi)
    return pts


def valid_paths(seed: int, count: int) -> list[list[tuple[float, float, float]]]:
    """``count`` random paths the loader accepts (a spline that cusps between stops is refused)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        pts = random_path(rng)
        try:
            waypoint_path(pts)
        except WaypointError:
            continue
        out.append(pts)
    return out


# -- the formula --------------------------------------------------------------------------


def _exact_heading_terms(path, i: int, t: float) -> tuple[float, ...]:
    """(v, theta, theta', theta'', v', v'') by eqs. (14)-(16) and their derivatives in 50
    digits, on the velocity ``p' = s_a^ka s_b^kb w`` multiplied out (no factor cancelled)."""
    with mpmath.workdps(50):
        a, b = mpmath.mpf(float(path.breaks[i])), mpmath.mpf(float(path.breaks[i + 1]))
        ka, kb = (int(v) for v in path.orders[i])
        ws = [[mpmath.mpf(float(v)) for v in path.wred[:, i, ax]] for ax in range(2)]

        def vel(tt, ax):
            dt = tt - a
            return dt**ka * (b - a - dt) ** kb * mpmath.polyval(ws[ax], dt)

        tm = mpmath.mpf(t)
        d = [[mpmath.diff(lambda u, ax=ax: vel(u, ax), tm, n) for n in range(3)] for ax in range(2)]
        (vx, ax_, jx), (vy, ay, jy) = d
        v2 = vx * vx + vy * vy
        speed = mpmath.sqrt(v2)
        num = vx * ay - ax_ * vy
        dnum = vx * jy - jx * vy
        dv2 = 2 * (vx * ax_ + vy * ay)
        va = vx * ax_ + vy * ay
        return tuple(
            float(v)
            for v in (
                speed,
                mpmath.atan2(vy, vx),
                num / v2,
                (dnum * v2 - num * dv2) / (v2 * v2),
                va / speed,
                (ax_ * ax_ + ay * ay + vx * jx + vy * jy) / speed - va * va / (v2 * speed),
            )
        )


def test_the_position_polynomial_and_the_factored_velocity_are_one_path():
    for pts in [HANG, *valid_paths(11, 4)]:
        path = waypoint_path(pts)
        for i in range(len(path.breaks) - 1):
            h = float(path.breaks[i + 1] - path.breaks[i])
            ka, kb = path.orders[i]
            for dt in np.linspace(0.0, h, 11):
                g = dt**ka * (h - dt) ** kb
                for ax in range(2):
                    v = np.polyval(np.polyder(path.coeffs[:, i, ax]), dt)
                    w = np.polyval(path.wred[:, i, ax], dt)
                    scale = 1.0 + float(np.max(np.abs(path.coeffs[:, i, ax])))
                    assert v == pytest.approx(g * w, abs=1e-12 * scale)


@pytest.mark.parametrize("seed", range(4))
def test_factored_heading_terms_equal_eqs_14_16_in_high_precision_up_to_a_stop(seed):
    path = waypoint_path(valid_paths(seed, 1)[0] if seed else HANG)
    stop_times = {float(v) for row in path.stops for v in row[:2]}
    for i in range(len(path.breaks) - 1):
        if not np.any(path.wred[:, i, :]):
            continue  # a stop's interval: at rest
        a, b = float(path.breaks[i]), float(path.breaks[i + 1])
        times = list(np.linspace(a, b, 9)[1:-1])
        if b in stop_times:
            times += [b - s for s in (1e-3, 1e-5, 1e-6)]
        if a in stop_times:
            times += [a + s for s in (1e-3, 1e-5, 1e-6)]
        for t in times:
            got = path.raw(t, i)
            want = _exact_heading_terms(path, i, t)
            speed, theta, thd, thdd, vd, vdd = want
            assert got[4] == pytest.approx(speed, rel=1e-9, abs=1e-15)
            assert math.remainder(got[5] - theta, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
            scale = 1.0 + abs(thd) + abs(thdd)
            assert got[6] == pytest.approx(thd, abs=1e-8 * scale)
            assert got[7] == pytest.approx(thdd, abs=1e-7 * scale)
            assert got[8] == pytest.approx(vd, abs=1e-9 * (1 + abs(vd)))
            assert got[9] == pytest.approx(vdd, abs=1e-7 * (1 + abs(vdd)))


def test_double_precision_eqs_14_16_cancel_near_a_stop_where_the_factored_form_does_not():
    """The cause of the hang: theta_r'' from eqs. (14)-(16) on the velocity itself."""
    from balbot_cli.reference.base import _heading_terms

    path = waypoint_path(HANG)
    i = int(np.searchsorted(path.breaks, 4.0)) - 1  # the interval landing on the stop at t = 4
    t = 4.0 - 1e-7
    _, _, vx, vy, ax, ay, jx, jy = path.kinematics(t)
    naive = _heading_terms(vx, vy, ax, ay, jx, jy, 0.0)[3]
    exact = _exact_heading_terms(path, i, t)[3]
    assert abs(path.raw(t, i)[7] - exact) < 1e-9
    assert abs(naive - exact) > 1e3 * abs(path.raw(t, i)[7] - exact)


@pytest.mark.parametrize("seed", range(6))
def test_the_path_is_c2_passes_its_waypoints_and_lands_on_stops_at_rest(seed):
    pts = valid_paths(100 + seed, 1)[0]
    path = waypoint_path(pts)
    ref = waypoints_reference(pts)
    n = len(path.breaks) - 1
    for k, (tk, xk, yk) in enumerate(pts):
        for i in {max(k - 1, 0), min(k, n - 1)}:
            dt = tk - float(path.breaks[i])
            pos = [float(np.polyval(path.coeffs[:, i, ax], dt)) for ax in range(2)]
            assert pos == pytest.approx([xk, yk], abs=1e-9)
    for k in range(1, n):  # C2 at every inner knot
        tk = float(path.breaks[k])
        left = [
            np.polyval(np.polyder(path.coeffs[:, k - 1, ax], d), tk - path.breaks[k - 1])
            for ax in range(2)
            for d in (1, 2)
        ]
        right = [np.polyval(np.polyder(path.coeffs[:, k, ax], d), 0.0) for ax in range(2) for d in (1, 2)]
        assert left == pytest.approx(right, abs=1e-9 * (1 + max(map(abs, left))))
    breaks = [float(b) for b in path.breaks]
    for t0, t1, _, _ in path.stops:
        # the moving intervals either side land and leave with zero velocity and acceleration
        ends = [(breaks.index(t0) - 1, t0), (breaks.index(t1), t1)]
        for i, t in ends:
            if 0 <= i < n:
                dt = t - breaks[i]
                scale = 1.0 + float(np.max(np.abs(path.coeffs[:, i, :])))
                for d in (1, 2):
                    for ax in range(2):
                        assert abs(np.polyval(np.polyder(path.coeffs[:, i, ax], d), dt)) < 1e-11 * scale
        for t in (t0, t1):
            # the speed's rate is continuous through the stop: it goes to zero linearly on both sides
            for side in (-1.0, 1.0):
                near, nearer = abs(ref.raw(t + side * 1e-5)[8]), abs(ref.raw(t + side * 1e-7)[8])
                assert nearer <= 0.02 * near + 1e-12, (t, side, near, nearer)


@pytest.mark.slow
def test_the_compiled_kernel_evaluates_the_python_formula():
    """The kernel's logged reference signals are waypoint_raw's at the same times."""
    pytest.importorskip("numba")
    from balbot_cli.simulation.compiled import simulate_compiled
    from balbot_cli.simulation.signals import SIGNAL_NAMES

    law = law_from_config(load_config(None))
    cols = [SIGNAL_NAMES.index(c) for c in ("x_ref", "y_ref", "v_ref", "theta_dot_ref")]
    for pts in [HANG, *valid_paths(7, 2)]:
        spec = ReferenceSpec(kind="waypoints", options=(("points", tuple(pts)),))
        ref = spec.reference()
        res = simulate_compiled(
            law=law, reference=spec, x0=np.zeros(8), duration=float(pts[-1][0]), settings=_settings()
        )
        want = np.array([[ref.raw(float(t))[k] for k in (0, 1, 4, 6)] for t in res.t])
        assert np.abs(res.signals[:, cols] - want).max() < 1e-12


# -- runs -------------------------------------------------------------------------------


def _settings(**kw) -> SimulationSettings:
    return SimulationSettings(**kw)


@pytest.mark.slow
def test_the_stop_after_a_turn_finishes_quickly_on_both_engines():
    law = law_from_config(load_config(None))
    x0 = np.zeros(8)
    res = simulate(law=law, reference=waypoints_reference(HANG), x0=x0, duration=10.0, settings=_settings(), name="wp")
    assert not res.metrics.fell and res.t[-1] == 10.0
    assert res.nfev < 20_000  # it hung before: the step size collapsed at the stop
    pytest.importorskip("numba")
    from balbot_cli.simulation.compiled import simulate_compiled

    spec = ReferenceSpec(kind="waypoints", options=(("points", tuple(HANG)),))
    comp = simulate_compiled(law=law, reference=spec, x0=x0, duration=10.0, settings=_settings(), name="wp")
    assert comp.nfev < 20_000
    for key in ("max_tilt_deg", "rms_error", "final_error", "peak_torque"):
        assert getattr(comp.metrics, key) == pytest.approx(getattr(res.metrics, key), rel=1e-5, abs=1e-8)


PATHS = 200
CHUNKS = 4


@pytest.mark.slow
@pytest.mark.parametrize("chunk", range(CHUNKS))
def test_200_random_paths_with_stops_turns_and_reversals_finish_on_both_engines(chunk):
    """Every path (a quarter of the 200 per chunk, so that the suite's workers share them) on the
    compiled engine and on scipy: each within the evaluation budget, the same fall verdict and
    the same peak tilt."""
    pytest.importorskip("numba")
    from balbot_cli.simulation.compiled import simulate_compiled

    law = law_from_config(load_config(None))
    settings = _settings()
    worst = 0.0
    paths = valid_paths(2026, PATHS)
    assert len(paths) == PATHS
    for k in range(chunk, PATHS, CHUNKS):
        pts = paths[k]
        duration = float(pts[-1][0])
        x0 = np.zeros(8)
        x0[0], x0[1] = pts[0][1], pts[0][2]
        budget = evaluation_budget(settings, duration)
        spec = ReferenceSpec(kind="waypoints", options=(("points", tuple(pts)),))
        comp = simulate_compiled(law=law, reference=spec, x0=x0, duration=duration, settings=settings, name=f"p{k}")
        assert comp.nfev <= budget
        res = simulate(law=law, reference=spec.reference(), x0=x0, duration=duration, settings=settings)
        assert res.nfev <= budget
        worst = max(worst, comp.nfev / duration, res.nfev / duration)
        assert res.metrics.fell == comp.metrics.fell
        if not res.metrics.fell:
            assert comp.metrics.max_tilt_deg == pytest.approx(res.metrics.max_tilt_deg, rel=1e-4, abs=1e-6)
    assert worst < 2_000  # evaluations per simulated second: far below the budget's 1e5


@pytest.mark.parametrize("engine", ["scipy", "compiled"])
def test_a_run_out_of_evaluations_is_one_line_exit_3_naming_scenario_and_time(tmp_path, engine):
    if engine == "compiled":
        pytest.importorskip("numba")
    cfg = EXAMPLE.replace("output_dt = 0.01", "output_dt = 0.01\nmax_evaluations = 1000")
    (tmp_path / "balbot.toml").write_text(cfg, encoding="utf-8")
    r = runner.invoke(
        app,
        ["simulate", "circle", "-c", str(tmp_path / "balbot.toml"), "--engine", engine, "--out", str(tmp_path / "out")],
    )
    assert r.exit_code == EXIT_NUMERICAL, r.output
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and re.match(
        r"balbot: error: circle: the integration stalled at t = [0-9.]+ s: 1000 ", lines[0]
    ), r.stderr
    assert not (tmp_path / "out").exists()


def test_the_budget_is_a_simulation_error_in_the_library():
    law = law_from_config(load_config(None))
    with pytest.raises(SimulationError, match=r"line: the integration stalled at t = .* 500 right-hand-side"):
        simulate(law=law, reference=waypoints_reference(HANG), x0=np.zeros(8), duration=10.0,
                 settings=_settings(max_evaluations=500), name="line")  # fmt: skip


def test_max_evaluations_is_a_whole_number_in_range(tmp_path):
    for value, pattern in (("1500.5", "whole number"), ("10", r"in \[1000, 1e\+12\]")):
        cfg = EXAMPLE.replace("output_dt = 0.01", f"output_dt = 0.01\nmax_evaluations = {value}")
        (tmp_path / "b.toml").write_text(cfg, encoding="utf-8")
        r = runner.invoke(app, ["validate", "-c", str(tmp_path / "b.toml")])
        assert r.exit_code == 2 and "simulation.max_evaluations" in r.stderr and re.search(pattern, r.stderr), r.stderr


def test_rest_speed_is_below_every_moving_sample():
    """Only a stop is at rest: a moving interval never reports a speed below REST_SPEED inside it."""
    path = waypoint_path(HANG)
    for i in range(len(path.breaks) - 1):
        if np.any(path.wred[:, i, :]):
            for t in np.linspace(path.breaks[i], path.breaks[i + 1], 50)[1:-1]:
                assert path.raw(float(t), i)[4] > REST_SPEED


# --------------------------------------------------------------------------- stops through the commands


def waypoint_config(tmp_path: Path, rows: list[tuple[float, float, float]], duration: float) -> Path:
    (tmp_path / "route.csv").write_text("t,x,y\n" + "".join(f"{t},{x},{y}\n" for t, x, y in rows))
    text = EXAMPLE + (
        f'\n[scenarios.route]\nreference = "waypoints"\nfile = "route.csv"\n'
        f"initial = {{ x = 0.0, y = 0.0 }}\nduration = {duration}\n"
    )
    return write(tmp_path, text)


def simulate_route(tmp_path: Path, rows, duration: float) -> dict[str, np.ndarray]:
    cfg = waypoint_config(tmp_path, rows, duration)
    out = tmp_path / "run"
    r = run("simulate", "route", "--config", str(cfg), "--out", str(out))
    assert r.exit_code == 0, r.output
    data = list(csv.reader(io.StringIO((out / "trajectory.csv").read_text())))
    cols = np.array(data[1:], dtype=float)
    return {name: cols[:, i] for i, name in enumerate(data[0])}


STOP = [(0, 0, 0), (0.5, 0.5, 0), (1, 1, 0), (2, 1, 0), (3, 1, 0), (4, 2, 0), (5, 3, 0), (6, 4, 0)]


def test_a_stop_is_exact_rest_and_the_spline_does_not_overshoot():
    ref = waypoints_reference(STOP)
    for t in np.linspace(1.0, 3.0, 41):
        s = ref(float(t))
        assert s.speed == 0.0 and tuple(s.pos) == (1.0, 0.0) and s.theta == 0.0 and s.theta_dot == 0.0
    xs = [ref(float(t)).pos[0] for t in np.linspace(0.0, 6.0, 601)]
    assert np.all(np.diff(xs) >= -1e-12)  # x never goes back: no overshoot and reversal
    assert max(xs) <= 4.0 + 1e-12


@pytest.mark.slow
def test_the_robot_stops_at_a_stop_without_spinning(tmp_path):
    d = simulate_route(tmp_path, STOP, 6.0)
    assert np.all(np.abs(np.unwrap(d["theta_ref"])) < 1e-9)  # the reference never turns
    assert np.max(np.abs(d["theta"])) < math.radians(1.0)  # nor does the robot
    wait = (d["t"] >= 2.0) & (d["t"] <= 3.0)
    assert np.ptp(d["x"][wait]) < 0.1 and np.max(np.abs(d["y"])) < 0.01
    assert np.max(np.abs(np.degrees(d["alpha"]))) < 20.0


@pytest.mark.slow
@pytest.mark.parametrize(("rows", "turn_deg"), [
    ([(0, 0, 0), (1, 1, 0), (2, 2, 0), (3, 2, 0), (5, 2, 0), (6, 2, 1), (7, 2, 2), (8, 2, 3)], 90.0),
    ([(0, 0, 0), (1, 1, 0), (2, 2, 0), (3, 2, 0), (5, 2, 0), (6, 1, 0), (7, 0, 0), (8, -1, 0)], -180.0),
], ids=["new direction", "reversal"])  # fmt: skip
def test_stop_and_go_in_a_new_direction_turns_in_place(tmp_path, rows, turn_deg):
    ref = waypoints_reference(rows)  # the stop lasts from t = 2 s to t = 5 s
    # while waiting the reference heading turns smoothly, with rate and acceleration consistent
    h = 1e-5
    for t in np.linspace(2.1, 4.9, 7):
        a, b, c = ref(float(t) - h), ref(float(t)), ref(float(t) + h)
        rate = math.remainder(c.theta - a.theta, 2 * math.pi) / (2 * h)
        assert b.speed == 0.0 and rate == pytest.approx(b.theta_dot, rel=1e-5, abs=1e-8)
        assert (c.theta_dot - a.theta_dot) / (2 * h) == pytest.approx(b.theta_ddot, rel=1e-4, abs=1e-6)
    turned = sum(ref(float(t)).theta_dot for t in np.linspace(2.0, 5.0, 3001)[:-1]) * 1e-3  # integral of theta'
    assert math.degrees(turned) == pytest.approx(turn_deg, abs=1e-3)
    assert ref(2.0).theta_dot == 0.0 and ref(5.0).theta_dot == 0.0
    d = simulate_route(tmp_path, rows, 8.0)
    wait = (d["t"] >= 3.0) & (d["t"] <= 5.0)
    theta = np.degrees(np.unwrap(d["theta"]))
    # the robot turns in place by the turn of the path (within a few degrees), not by more
    assert theta[d["t"] <= 5.0][-1] == pytest.approx(turn_deg, abs=5.0)
    assert np.max(np.abs(theta)) < abs(turn_deg) + 5.0
    assert np.ptp(d["x"][wait]) < 0.05 and np.ptp(d["y"][wait]) < 0.05
    assert np.max(np.abs(np.degrees(d["alpha"]))) < 20.0


@pytest.mark.parametrize("rows", [
    [(0, 0, 0), (1, 1, 0), (2, 2, 0), (3, 1, 0), (4, 0, 0)],  # reversal without a stop
    [(0, 0, 0), (1, 1, 0), (2, 1, 1e-3), (3, 0, 0), (4, -1, 0)],  # a hairpin tighter than a robot can turn
], ids=["reversal", "hairpin"])  # fmt: skip
def test_a_heading_jump_between_stops_is_refused(tmp_path, rows):
    cfg = waypoint_config(tmp_path, rows, 4.0)
    for args in (["validate"], ["simulate", "route"], ["check"]):
        one_line_error(
            run(*args, "--config", str(cfg)),
            r"route\.csv: the path reverses or has a cusp near t = [0-9.]+ s: its heading jumps by \d+ deg",
            r"repeat the waypoint",
        )
    with pytest.raises(WaypointError):
        waypoints_reference(rows)


def test_a_waypoint_path_faster_than_a_robot_is_refused(tmp_path):
    cfg = waypoint_config(tmp_path, [(0, 0, 0), (1, 500, 0), (2, 1000, 0)], 2.0)
    one_line_error(run("validate", "--config", str(cfg)), r"reaches 500 m/s at t = .*, faster than 100 m/s")
