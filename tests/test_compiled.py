"""The compiled single run (``simulation/compiled.py``) against the scipy single run.

The two engines integrate the same closed loop with different methods: the compiled
kernel with Dormand-Prince 5(4) (numba), the scipy path with DOP853 (``solve_ivp``),
both at the configured rtol = 1e-8, atol = 1e-10. Every metric must agree to 1e-6 and
the discrete ones (fell, number of switches) exactly, as for the batch engine.

Trajectories are held to ``TRAJ_TOL = 1e-5`` of each column's scale (1 + its largest
magnitude) at every logged sample. Why that much and no more: each engine keeps its
local error per step below rtol |y| + atol (~1e-8 of the scale); over a run this grows
into a global error of a few 1e-8 to 1e-6 of the scale (measured on 40 random robots:
at most 1e-6 on circle, line and figure-eight references), larger where the loop
amplifies it (a sgn(d_v) switch moved by 1e-10 s, the torque limit's kinks). Both
engines' trajectories lie within that of the converged solution (a test runs a 1e-12
reference), so their difference is at most the sum, and 1e-5 is that bound with a
tenfold margin; a wrong equation, a stale signal or a dense-output bug would show as
1e-3 or more.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from test_batch import assert_metrics_close
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.config import load_config, loads_config
from balbot_cli.controller import initial_sign
from balbot_cli.design import inner_loop_gains
from balbot_cli.errors import ConfigError, SimulationError
from balbot_cli.model import PHI1, PHI2, X, Y, initial_state
from balbot_cli.pipeline import law_from_config, simulate_scenario, simulation_engine
from balbot_cli.simulation import SimulationSettings, compute_metrics, log_signals, simulate
from balbot_cli.simulation import batch as batch_mod
from balbot_cli.simulation import engine as engine_mod
from balbot_cli.simulation.batch import BatchResult, ReferenceSpec, batch_constants, kernel_args, simulate_batch
from balbot_cli.simulation.compiled import simulate_compiled

ROOT = Path(__file__).resolve().parents[1]
TRAJ_TOL = 1e-5
CFG = load_config(None)
BASE = law_from_config(CFG)
runner = CliRunner()


def reference_of(kind: str, rng: np.random.Generator) -> ReferenceSpec:
    """A random reference of a kind (waypoints: a path through five points, no stop)."""
    if kind == "circle":
        opts = (
            ("center", (0.0, rng.uniform(0.5, 2.0))),
            ("radius", rng.uniform(0.5, 2.0)),
            ("speed", rng.uniform(-1.5, 1.5)),
        )
    elif kind == "line":
        opts = (("start", (0.0, 0.0)), ("heading", rng.uniform(-3.0, 3.0)), ("speed", rng.uniform(0.2, 1.5)))
    elif kind == "figure8":
        opts = (("center", (0.0, 0.0)), ("size", rng.uniform(0.5, 2.0)), ("period", rng.uniform(8.0, 20.0)))
    else:
        opts = (("points", ((0, 0, 0), (2, 1, 0), (4, 2, 1), (6, 2, 2.5), (8, 0, 4), (10, -1, 3))),)
    return ReferenceSpec(kind=kind, options=opts)


def random_case(random_robot, rng: np.random.Generator, kind: str):
    """A random robot (torque-limited 40 % of the time), its own inner poles (scaled by
    sqrt(g / l)), the default yaw and outer gains, a random reference and start."""
    robot = random_robot(rng)
    if rng.uniform() < 0.4:
        robot = dataclasses.replace(robot, tau_max=rng.uniform(0.3, 3.0) * robot.m0 * robot.g * robot.l)
    w = math.sqrt(robot.g / robot.l)
    gains = inner_loop_gains(robot, sorted(-w * rng.uniform(1.0, 3.0, 3)))
    law = dataclasses.replace(BASE, robot=robot, gains=gains)
    spec = reference_of(kind, rng)
    x0 = initial_state(
        robot,
        x=rng.uniform(-0.5, 0.5),
        y=rng.uniform(-0.5, 0.5),
        theta=rng.uniform(-1.0, 1.0),
        alpha=rng.uniform(-0.2, 0.2),
    )
    return law, spec, x0


def both(law, spec, x0, duration, settings=None):
    settings = settings or CFG.simulation
    c = simulate_compiled(law=law, reference=spec, x0=x0, duration=duration, settings=settings)
    s = simulate(law=law, reference=spec.reference(), x0=x0, duration=duration, settings=settings)
    return c, s


def assert_trajectories_close(c, s, label=""):
    """States, heading and signals at every logged sample within TRAJ_TOL of each column's scale."""
    assert len(c.t) == len(s.t), label
    if not s.metrics.fell:
        np.testing.assert_array_equal(c.t, s.t)
    else:  # the grid up to the fall, then the fall point
        np.testing.assert_array_equal(c.t[:-1], s.t[:-1])
        assert abs(c.t[-1] - s.t[-1]) <= 1e-6, label
    for what, a, b in (("states", c.states, s.states), ("signals", c.signals, s.signals)):
        scale = 1.0 + np.max(np.abs(b), axis=0)
        err = np.max(np.abs(a - b), axis=0) / scale
        assert np.all(err <= TRAJ_TOL), f"{label} {what}: worst {err.max():.2e} in column {int(err.argmax())}"
    np.testing.assert_allclose(c.theta, s.theta, rtol=0, atol=TRAJ_TOL * (1 + np.max(np.abs(s.theta))))
    assert len(c.switch_times) == len(s.switch_times), label
    np.testing.assert_allclose(c.switch_times, s.switch_times, rtol=0, atol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["circle", "line", "figure8"])
def test_compiled_run_equals_scipy_run_on_random_robots(random_robot, kind):
    rng = np.random.default_rng({"circle": 131, "line": 132, "figure8": 133}[kind])
    limited = 0
    for i in range(5):
        law, spec, x0 = random_case(random_robot, rng, kind)
        c, s = both(law, spec, x0, 10.0)
        assert c.engine == "compiled" and s.engine == "scipy"
        assert_metrics_close(c.metrics, s.metrics, f"{kind}[{i}]")
        assert_trajectories_close(c, s, f"{kind}[{i}]")
        limited += law.robot.tau_max is not None
    assert limited >= 1  # the torque limit is exercised


@pytest.mark.slow
def test_compiled_waypoints_against_the_converged_run():
    """A waypoint reference has piecewise-constant jerk, which the feed-forward theta_r''
    passes into the right-hand side: a jump at every knot, where both integrators lose
    their order. The compiled engine stays within 1e-6 of the converged solution (a
    scipy run at rtol 1e-12) at the default tolerances; at tight tolerances the two
    engines agree to 1e-6 like everywhere else (at the default ones DOP853 strays to
    ~1e-6 on some robots: measured 1.1e-6 against the kernel's 1.8e-8 on this one)."""
    robot = dataclasses.replace(BASE.robot, tau_max=3.0)
    law = dataclasses.replace(BASE, robot=robot)
    spec = reference_of("waypoints", np.random.default_rng(0))
    x0 = initial_state(robot, x=-0.13144748, y=0.06247855, theta=0.3, alpha=0.14463173)
    converged = simulate(
        law=law, reference=spec.reference(), x0=x0, duration=10.0, settings=SimulationSettings(rtol=1e-12, atol=1e-14)
    )
    c = simulate_compiled(law=law, reference=spec, x0=x0, duration=10.0, settings=CFG.simulation)
    assert_metrics_close(c.metrics, converged.metrics, "compiled vs converged")
    assert_trajectories_close(c, converged, "compiled vs converged")
    tight = SimulationSettings(rtol=1e-10, atol=1e-12)
    c, s = both(law, spec, x0, 10.0, tight)
    assert_metrics_close(c.metrics, s.metrics, "waypoints at rtol 1e-10")
    assert_trajectories_close(c, s, "waypoints at rtol 1e-10")


@pytest.mark.slow
def test_both_engines_are_within_the_trajectory_tolerance_of_the_converged_run(random_robot):
    """The justification of TRAJ_TOL: each engine alone is that close to the converged solution."""
    rng = np.random.default_rng(134)
    for kind in ("circle", "figure8"):
        law, spec, x0 = random_case(random_robot, rng, kind)
        c, s = both(law, spec, x0, 10.0)
        converged = simulate(
            law=law,
            reference=spec.reference(),
            x0=x0,
            duration=10.0,
            settings=SimulationSettings(rtol=1e-12, atol=1e-14),
        )
        assert_trajectories_close(c, converged, f"compiled {kind}")
        assert_trajectories_close(s, converged, f"scipy {kind}")


def segment_signs(res, law, ref) -> np.ndarray:
    """sgn(d_v) in force at each logged sample: the initial sign, flipped at each switch."""
    th = law.robot.r / law.robot.b * (res.states[0, PHI1] - res.states[0, PHI2])
    r0 = ref.raw(0.0)
    sgn0 = initial_sign((r0[0] - res.states[0, X]) * math.cos(th) + (r0[1] - res.states[0, Y]) * math.sin(th))
    flips = np.searchsorted(np.asarray(res.switch_times), res.t, side="left")
    return sgn0 * (-1.0) ** flips


def test_kernel_signals_are_log_signals(random_robot):
    """The signals the kernel logs are log_signals of its own states, to round-off."""
    rng = np.random.default_rng(135)
    switched = 0
    for kind in ("circle", "line", "figure8", "waypoints"):
        law, spec, x0 = random_case(random_robot, rng, kind)
        if kind == "waypoints":
            law = BASE
        c = simulate_compiled(law=law, reference=spec, x0=x0, duration=8.0, settings=CFG.simulation)
        switched += len(c.switch_times) > 0
        ref = spec.reference()
        want = log_signals(c.t, np.asarray(c.states), segment_signs(c, law, ref), law, ref)
        scale = 1.0 + np.max(np.abs(want), axis=0)
        assert np.all(np.max(np.abs(c.signals - want), axis=0) / scale <= 1e-12), kind
    assert switched >= 2  # the segment signs are exercised


def test_kernel_metrics_are_compute_metrics_of_its_log(random_robot):
    """The metrics the kernel accumulates (what the batch reports) are compute_metrics of the
    samples it logs, to round-off; and a robot's row in a batch is its single compiled run's
    row, bit for bit (the log only adds writes)."""
    rng = np.random.default_rng(136)
    kernel = batch_mod._kernel()
    for kind in ("circle", "line", "figure8"):
        cases = [random_case(random_robot, rng, kind) for _ in range(3)]
        laws, x0s = [c[0] for c in cases], np.array([c[2] for c in cases])
        spec = cases[0][1]
        batch = simulate_batch(laws=laws, reference=spec, x0=x0s, duration=8.0, settings=CFG.simulation)
        for i, law in enumerate(laws):
            mc, ic = batch_constants([law])
            o = law.outer
            args = kernel_args(
                mc=mc, ic=ic, outer=np.array([o.a1, o.a2, o.a3, o.d0, o.a0]), reference=spec, x0=x0s[i],
                duration=8.0, settings=CFG.simulation, log=True,
            )  # fmt: skip
            table, final, info, rows, _ = kernel(*args)
            np.testing.assert_array_equal(table[0], batch.table[i])
            np.testing.assert_array_equal(final[0], batch.final_state[i])
            n = int(info[0, 0])
            single = BatchResult(table=table, final_state=final).metrics(0)
            from_log = compute_metrics(
                rows[0, :n, 0], rows[0, :n, 1:9], rows[0, :n, 9:], fell_at=single.fell_at, switches=single.switches,
                dt=0.01,
            )  # fmt: skip
            for key, v in single.as_dict().items():
                w = from_log.as_dict()[key]
                if isinstance(w, float):
                    assert abs(v - w) <= 1e-12 * max(1.0, abs(w)), (kind, i, key, v, w)
                else:
                    assert v == w, (kind, i, key, v, w)


def test_compiled_run_falls_like_the_scipy_run():
    """Pushed over (large initial tilt, small torque limit): the same fall time and the fall
    point as the last sample; beyond the limit at t = 0: one sample, fallen at 0."""
    robot = dataclasses.replace(BASE.robot, tau_max=1.0)
    law = dataclasses.replace(BASE, robot=robot)
    settings = SimulationSettings(fall_deg=45.0)
    spec = ReferenceSpec(kind="line", options=(("start", (0.0, 0.0)), ("heading", 0.0), ("speed", 0.0)))
    outcomes = []
    for alpha, rate in ((0.05, 0.1), (0.3, 1.0), (0.25, 0.0), (0.9, 0.0)):
        x0 = initial_state(robot, alpha=alpha, alpha_dot=rate)
        c, s = both(law, spec, x0, 4.0, settings)
        assert_metrics_close(c.metrics, s.metrics, f"alpha {alpha}")
        assert_trajectories_close(c, s, f"alpha {alpha}")
        if c.metrics.fell:
            assert c.t[-1] == c.metrics.fell_at
            assert math.isclose(c.metrics.max_tilt_deg, 45.0, rel_tol=1e-9) or alpha > math.radians(45)
        outcomes.append(c.metrics.fell)
    assert outcomes[0] is False and outcomes[1] is True
    assert c.metrics.fell_at == 0.0 and len(c.t) == 1 and c.t[0] == 0.0


@pytest.mark.parametrize(
    ("status", "message"),
    [(batch_mod.STATUS_CHATTER, "switched 10000 times"), (batch_mod.STATUS_STEP, "solver failed")],
)
def test_kernel_failures_raise_like_the_scipy_path(monkeypatch, status, message):
    """A chattering sgn(d_v) or a vanishing step is a SimulationError naming the time, as in the scipy path."""
    real = batch_mod._kernel()

    def failing(*args):
        table, final, info, *logs = real(*args)
        table = table.copy()
        table[0, 10] = status
        return (table, final, info, *logs)

    monkeypatch.setattr("balbot_cli.simulation.compiled._kernel", lambda: failing)
    sc = CFG.scenario("line")
    with pytest.raises(SimulationError, match=message) as err:
        simulate_compiled(
            law=BASE, reference=ReferenceSpec(kind=sc.reference, options=sc.options), x0=np.zeros(8), duration=1.0,
            settings=CFG.simulation, name="line",
        )  # fmt: skip
    assert str(err.value).startswith("line: ") and "t = 1 s" in str(err.value)


def test_compiled_result_is_read_only_and_complete():
    res = simulate_scenario(CFG, "circle", engine="compiled")
    assert res.engine == "compiled" and res.scenario == "circle" and res.nfev > 0
    assert res.states.shape == (len(res.t), 8) and res.signals.shape == (len(res.t), len(res.signal_names))
    for arr in (res.t, res.states, res.theta, res.signals):
        assert not arr.flags.writeable
    ticks = []
    simulate_scenario(CFG, "line", engine="compiled", progress=ticks.append)
    assert ticks == [1.0]


# --------------------------------------------------------------------------- choosing the engine


def fake_cache(monkeypatch, *, loaded: bool, cached: bool) -> list[str]:
    calls: list[str] = []

    def kernel_loaded() -> bool:
        calls.append("loaded")
        return loaded

    def kernel_cached() -> bool:
        calls.append("cached")
        return cached

    monkeypatch.setattr(batch_mod, "kernel_loaded", kernel_loaded)
    monkeypatch.setattr(batch_mod, "kernel_cached", kernel_cached)
    return calls


def test_auto_takes_the_compiled_kernel_only_where_it_pays(monkeypatch):
    choose = engine_mod.choose_engine
    long, short = engine_mod.AUTO_MIN_SECONDS, engine_mod.AUTO_MIN_SECONDS - 1.0
    calls = fake_cache(monkeypatch, loaded=False, cached=False)
    assert choose("auto", method="DOP853", seconds=1e6) == "scipy"  # nothing cached: never compile
    calls = fake_cache(monkeypatch, loaded=False, cached=True)
    assert choose("auto", method="DOP853", seconds=long) == "compiled"
    assert choose("auto", method="RK45", seconds=long) == "compiled"
    assert choose("auto", method="DOP853", seconds=short) == "scipy"  # loading would cost more than it saves
    assert choose("auto", method="Radau", seconds=long) == "scipy"  # a stiff solver stays on scipy
    calls = fake_cache(monkeypatch, loaded=True, cached=True)
    assert choose("auto", method="DOP853", seconds=0.0) == "compiled"  # loaded already: always worth it
    calls = fake_cache(monkeypatch, loaded=False, cached=True)
    assert choose("scipy", method="DOP853", seconds=long) == "scipy"
    assert choose("compiled", method="DOP853", seconds=0.0) == "compiled"
    assert calls == []  # an explicit choice asks nothing
    with pytest.raises(ValueError, match="engine 'fast'"):
        choose("fast", method="DOP853", seconds=0.0)


@pytest.mark.slow
def test_the_config_chooses_the_engine_and_refuses_what_cannot_run(monkeypatch):
    fake_cache(monkeypatch, loaded=True, cached=True)
    text = (ROOT / "examples" / "robot.toml").read_text()
    assert simulation_engine(CFG) == "compiled"
    scipy_cfg = loads_config(text.replace("[simulation]\n", '[simulation]\nengine = "scipy"\n'), "s.toml")
    assert scipy_cfg.simulation.engine == "scipy" and simulation_engine(scipy_cfg) == "scipy"
    assert simulation_engine(scipy_cfg, engine="compiled") == "compiled"  # --engine overrides
    radau = loads_config(text.replace("[simulation]\n", '[simulation]\nmethod = "Radau"\n'), "r.toml")
    assert simulation_engine(radau) == "scipy"
    with pytest.raises(ConfigError, match=r"--engine compiled: .* simulation.method = Radau"):
        simulation_engine(radau, engine="compiled")
    with pytest.raises(ConfigError, match=r"r.toml: simulation.engine = 'compiled': .*Radau"):
        loads_config(text.replace("[simulation]\n", '[simulation]\nmethod = "Radau"\nengine = "compiled"\n'), "r.toml")
    with pytest.raises(ConfigError, match=r"simulation.engine = 'numba': expected one of auto, scipy, compiled"):
        loads_config(text.replace("[simulation]\n", '[simulation]\nengine = "numba"\n'), "e.toml")
    fw = load_config(ROOT / "examples" / "firmware.toml")
    assert simulation_engine(fw) == "scipy"  # the firmware loop has its own stepper
    assert simulation_engine(fw, ideal=True) == "compiled"
    with pytest.raises(ConfigError, match=r"--engine compiled: .*firmware.toml has a \[firmware\] table"):
        simulation_engine(fw, engine="compiled")
    assert simulate_scenario(fw, "line").engine == "scipy"


@pytest.mark.slow
@pytest.mark.parametrize("duration", [20.0, 70.0])
def test_the_pipeline_runs_every_scenario_on_one_engine(monkeypatch, duration):
    """run_pipeline weighs loading the kernel against all its runs together (2 scenarios)."""
    from balbot_cli.pipeline import run_pipeline, summarize

    text = (ROOT / "examples" / "robot.toml").read_text().replace("duration = 20.0", f"duration = {duration}")
    cfg = loads_config(text, "long.toml")
    calls = fake_cache(monkeypatch, loaded=False, cached=True)
    res = run_pipeline(cfg, cascade=False, loci=False)
    enough = sum(s.duration for s in cfg.scenarios) >= engine_mod.AUTO_MIN_SECONDS
    assert enough == (duration == 70.0)
    want = "compiled" if enough else "scipy"
    assert {r.engine for r in res.runs} == {want}
    assert calls.count("cached") == (1 if enough else 0)
    assert {s.engine for s in summarize(res).scenarios.values()} == {want}


@pytest.mark.slow
def test_simulate_cli_records_and_takes_the_engine(tmp_path):
    for engine in ("scipy", "compiled"):
        r = runner.invoke(app, ["simulate", "line", "--json", "--engine", engine])
        assert r.exit_code == 0, r.output
        assert json.loads(r.output)["engine"] == engine
    r = runner.invoke(app, ["simulate", "line", "--engine", "compiled"])
    assert "(ideal continuous loop, compiled engine, Dormand-Prince 5(4))" in r.output
    r = runner.invoke(app, ["simulate", "line", "--engine", "scipy"])
    assert "(ideal continuous loop, scipy solve_ivp DOP853)" in r.output
    out = tmp_path / "run"
    r = runner.invoke(app, ["simulate", "circle", "--engine", "compiled", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert json.loads((out / "metrics.json").read_text())["engine"] == "compiled"
    rows = (out / "trajectory.csv").read_text().splitlines()
    assert len(rows) == 1 + 2001 and rows[0].startswith("t,x,y,theta")
    r = runner.invoke(app, ["simulate", "line", "--engine", "numba"])
    assert r.exit_code == 2 and "--engine numba: expected one of auto, scipy, compiled" in r.output
    r = runner.invoke(app, ["simulate", "line", "-c", str(ROOT / "examples" / "firmware.toml"), "--engine", "compiled"])
    assert r.exit_code == 2 and "--engine chooses for the continuous loop: add --ideal" in r.output
    assert "its compiled kernel runs the sweeps of balbot robust and tune" in r.output  # not "no compiled engine"


# --------------------------------------------------------------------------- the cache probe


def run_python(code: str, cache: Path) -> str:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, env=env, cwd=ROOT, timeout=600
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip()


@pytest.mark.slow
def test_a_cold_cache_costs_no_numba_import(tmp_path):
    """An empty NUMBA_CACHE_DIR: not cached, and finding that out does not import numba; auto
    then runs a long scenario on scipy (it never compiles)."""
    text = (ROOT / "examples" / "robot.toml").read_text().replace("duration = 20.0", "duration = 100.0")
    (tmp_path / "long.toml").write_text(text)
    out = run_python(
        f"""
        import sys
        from balbot_cli.simulation.batch import kernel_cached
        from balbot_cli.config import load_config
        from balbot_cli.pipeline import simulation_engine
        cfg = load_config({str(tmp_path / "long.toml")!r})
        print(kernel_cached(), simulation_engine(cfg), 'numba' in sys.modules)
        """,
        tmp_path / "empty-cache",
    )
    assert out == "False scipy False"


@pytest.mark.slow
def test_the_cache_probe_predicts_numbas_own_cache_hit(tmp_path, monkeypatch):
    """A fresh NUMBA_CACHE_DIR: cold; with the kernel's cache files numba wrote (copied from
    this process's cache, which the first compiled run filled) warm in a fresh process, numba
    itself then confirming a cache hit and no compilation; with other sources (another
    digest) the probe says cold and numba finds nothing either."""
    cache = tmp_path / "numba-cache"
    assert run_python("from balbot_cli.simulation.batch import kernel_cached; print(kernel_cached())", cache) == "False"
    simulate_scenario(CFG, "line", engine="compiled")  # this process's kernel: compiled or loaded, on disk
    source = Path(batch_mod._kernel()._cache.cache_path)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    folder = batch_mod._cache_folder()  # where numba looks with that NUMBA_CACHE_DIR
    assert folder is not None and folder.parent == cache
    folder.mkdir(parents=True)
    files = list(source.glob("_batch_kernel.make_kernel.locals.kernel-*"))
    assert {f.suffix for f in files} == {".nbi", ".nbc"}
    for f in files:
        shutil.copy2(f, folder / f.name)
    second = run_python(
        """
        from balbot_cli.simulation import batch
        from balbot_cli.simulation.engine import choose_engine
        from balbot_cli.config import load_config
        from balbot_cli.pipeline import simulate_scenario
        warm = batch.kernel_cached()
        short = choose_engine("auto", method="DOP853", seconds=20.0)  # not loaded yet: scipy is quicker
        longer = choose_engine("auto", method="DOP853", seconds=1000.0)
        simulate_scenario(load_config(None), "line", engine="compiled")
        stats = batch._kernel().stats
        hits, misses = sum(stats.cache_hits.values()), sum(stats.cache_misses.values())
        print(warm, short, longer, hits, misses, choose_engine("auto", method="DOP853", seconds=0.0))
        """,
        cache,
    )
    assert second == "True scipy compiled 1 0 compiled"
    other = run_python(
        """
        from balbot_cli.simulation import batch
        batch._source_digest = lambda: "other sources"
        kernel = batch._kernel()
        probe = batch.kernel_args(
            mc=batch.np.zeros((1, batch.N_MODEL)), ic=batch.np.zeros((1, batch.N_INNER)),
            outer=batch.np.zeros(batch.N_OUTER),
            reference=batch.ReferenceSpec(kind="line", options=(("start", (0.0, 0.0)), ("heading", 0.0),
                                                               ("speed", 1.0))),
            x0=batch.np.zeros((1, 8)), duration=1.0, settings=batch.SimulationSettings(), log=False)
        sig = tuple(kernel.typeof_pyval(a) for a in probe)
        print(batch.kernel_cached(), kernel._cache.load_overload(sig, kernel.targetctx) is None)
        """,
        cache,
    )
    assert other == "False True"
    for index in cache.rglob("*.nbi"):
        index.write_bytes(b"not an index")
    assert run_python("from balbot_cli.simulation.batch import kernel_cached; print(kernel_cached())", cache) == "False"


def test_kernel_args_have_one_signature_whatever_the_inputs():
    """Read-only, non-contiguous or integer inputs give the same kernel argument types, so the
    one cached signature the probe asks for is the one every call uses."""
    kernel = batch_mod._kernel()
    sc = CFG.scenario("circle")
    mc, ic = batch_constants([BASE])
    wp = ReferenceSpec(kind="waypoints", options=(("points", ((0, 0, 0), (1, 1, 0), (2, 2, 1))),))
    signatures = set()
    for spec, x0 in (
        (ReferenceSpec(kind=sc.reference, options=sc.options), np.zeros(8)),
        (wp, np.arange(16, dtype=np.int64)[::2]),
    ):
        ro = mc.copy()
        ro.setflags(write=False)
        args = kernel_args(
            mc=ro, ic=ic, outer=np.ones(5), reference=spec, x0=x0, duration=2, settings=CFG.simulation, log=True
        )
        signatures.add(tuple(kernel.typeof_pyval(a) for a in args))
    assert len(signatures) == 1
    table, *_ = kernel(*args)
    assert BatchResult(table=table, final_state=np.zeros((1, 8))).status[0] == batch_mod.STATUS_OK
