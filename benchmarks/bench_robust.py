"""Benchmark of ``balbot robust``: the batch sweep, its margins and region, the engines, side by side.

1. ``balbot robust`` over 1000 samples x the 20 s circle, metrics included, requirements
   on scenario metrics only, as a fresh process (start-up included): cold numba cache
   (an empty ``NUMBA_CACHE_DIR``) and warm (the same cache again).
2. The single-run simulation (scipy ``solve_ivp``, DOP853) looped over 20 of the same
   samples, scaled to 1000; the speed-up of the warm batch run over it; the largest
   metric difference batch vs single run on those 20.
3. The tilt-loop margins of 1000 samples at once (what a config with loop limits adds),
   beside the exact analysis of one loop.
4. The region of attraction, 41 x 41 grid, holding a point under the torque limit.
5. One ``balbot simulate`` circle run on each engine (scipy, and the compiled kernel
   already loaded) beside the same closed loop built from python-control's ``nlsys`` +
   ``interconnect`` + ``input_output_response`` at the same tolerances (a lean build: two
   blocks, the plant and a static controller, scalar math on ``x.tolist()``, parameters
   from ``params``); in-process, best of several runs. Then the one-time cost of loading
   the cached kernel into a fresh process (importing numba, loading the machine code), and
   the wall time of the command ``balbot simulate circle`` as a fresh process: ``--engine
   scipy``, ``--engine compiled`` (warm cache), the default ``auto`` with a warm and with a
   cold cache.
6. Optionally (``--dask``) the 1000-sample sweep on a 2-worker LocalCluster.
7. With ``[firmware]`` (``examples/firmware.toml``: 100 Hz, 2 ms delay, 20 Hz velocity
   filter, noisy IMU, 2048-count encoders, DC motors), 200 samples x the 20 s circle on
   the compiled firmware kernel (in-process, warm), beside the single firmware run
   (``simulate_firmware``) looped over 5 of them and scaled; their largest metric
   difference.

Run:  python benchmarks/bench_robust.py [--dask]

Figures recorded with part 5 on the 2-core machine, behind ``engine = "auto"``
(``balbot_cli/simulation/engine.py``, ``AUTO_MIN_SECONDS = 120``): compiling the kernel the
first time (a cold cache) takes ~20 s; once loaded, a run costs milliseconds instead of
scipy's ~0.15 s; a fresh ``balbot simulate circle`` (20 s) takes ~0.3 s longer on the
compiled engine than on scipy (importing numba, ~0.3 s, and loading the cached kernel,
~0.5 s in all, against scipy's import of ``scipy.integrate`` and its 0.08 s run); scipy then
costs ~2-4 ms per simulated second of the default robot at the default tolerances, the
kernel ~0.1-0.3 ms, so the load pays for itself after ~100-160 simulated seconds.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

UNCERTAINTY = """
[uncertainty]
samples = 1000
seed = 1
m0 = "20%"
l = "10%"
Jy = { normal = "5%" }
r = { uniform = [0.098, 0.102] }
tau_max = "10%"
"""


def bench_config_text() -> str:
    """The default robot with tau_max, the circle only, requirements on scenario metrics only."""
    from balbot_cli.config import default_config_text

    text = default_config_text().replace("# tau_max = 6.0", "tau_max = 6.0")
    head = text[: text.index("\n[scenarios.line]")]
    return (
        head
        + "\n[requirements]\nmax_tilt_deg = 15.0\nmax_final_error = 0.05\nmax_settling_time = 15.0\nmax_torque = 5.0\n"
        + UNCERTAINTY
    )


def run_cli(path: Path, cache: str, *extra: str) -> float:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache, "CI": "1"}
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "balbot_cli", "robust", "-c", str(path), "--no-region", "--json", *extra],
        check=True,
        capture_output=True,
        env=env,
        cwd=ROOT,
    )
    return time.perf_counter() - t0


def run_simulate(cache: str, *extra: str) -> float:
    """Wall time of ``balbot simulate circle`` (default robot) as a fresh process."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache, "CI": "1"}
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "balbot_cli", "simulate", "circle", *extra],
        check=True,
        capture_output=True,
        env=env,
        cwd=ROOT,
    )
    return time.perf_counter() - t0


LOAD_PROBE = """
import json, time
from balbot_cli.config import load_config
from balbot_cli.pipeline import simulate_scenario
from balbot_cli.simulation.batch import kernel_cached
cfg = load_config(None)
t0 = time.perf_counter(); warm = kernel_cached(); t1 = time.perf_counter()
simulate_scenario(cfg, "circle", engine="compiled"); t2 = time.perf_counter()
simulate_scenario(cfg, "circle", engine="compiled"); t3 = time.perf_counter()
assert warm
print(json.dumps({"probe": t1 - t0, "first": t2 - t1, "second": t3 - t2}))
"""


def fresh_process_load(cache: str) -> dict[str, float]:
    """The one-time cost of the compiled engine in a fresh process with a warm cache (best of 3)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    runs = []
    for _ in range(3):
        out = subprocess.run(
            [sys.executable, "-c", LOAD_PROBE], check=True, capture_output=True, text=True, env=env, cwd=ROOT
        )
        runs.append(json.loads(out.stdout))
    return min(runs, key=lambda r: r["probe"] + r["first"])


def lean_python_control(cfg, law, scen, x0):
    import control as ct

    from balbot_cli.controller import inner_constants, inner_core, outer_core
    from balbot_cli.model import dynamics_core, model_constants
    from balbot_cli.pipeline import make_reference

    ref = make_reference(scen)
    o = law.outer
    params = {"cm": model_constants(law.robot), "ci": inner_constants(law), "rb": law.robot.r / law.robot.b}

    def plant_update(t, x, u, params):
        return dynamics_core(x.tolist(), float(u[0]), float(u[1]), params["cm"])

    def controller_output(t, x, u, params):
        xx, y, phi1, phi2, alpha, w3, v, w5 = u.tolist()
        r = ref.raw(t)
        out = outer_core(xx, y, params["rb"] * (phi1 - phi2), v, w5, r, o.a1, o.a2, o.a3, o.d0, o.a0, None)
        tau = inner_core(alpha, w3, v, w5, out[6], out[7], out[8], params["ci"], r)
        return np.array([tau[0], tau[1]])

    states = [f"s{i}" for i in range(8)]
    plant = ct.nlsys(plant_update, None, inputs=["tau1", "tau2"], outputs=states, states=8, name="plant", params=params)
    controller = ct.nlsys(
        None, controller_output, inputs=states, outputs=["tau1", "tau2"], name="controller", params=params
    )
    loop = ct.interconnect([plant, controller], inputs=[], outputs=states, name="loop", params=params)
    t = np.arange(0.0, scen.duration + 1e-9, cfg.simulation.output_dt)
    t0 = time.perf_counter()
    ct.input_output_response(
        loop,
        t,
        0,
        x0,
        solve_ivp_method="DOP853",
        solve_ivp_kwargs={"rtol": cfg.simulation.rtol, "atol": cfg.simulation.atol},
    )
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dask", action="store_true", help="also time the sweep on a 2-worker LocalCluster")
    args = ap.parse_args()
    cpu = platform.processor() or platform.machine()
    print(f"machine: {cpu}, {os.cpu_count()} cores, python {platform.python_version()}")
    print(f"load average at start: {os.getloadavg()[0]:.2f}")

    from balbot_cli.config import loads_config
    from balbot_cli.pipeline import law_from_config, scenario_initial_state, simulate_scenario
    from balbot_cli.pipeline.robust import _laws
    from balbot_cli.robust import draw_samples
    from balbot_cli.simulation import simulate
    from balbot_cli.simulation.batch import ReferenceSpec, simulate_batch

    text = bench_config_text()
    tmp = tempfile.mkdtemp(prefix="bench-robust-")
    path = Path(tmp) / "bench.toml"
    path.write_text(text)
    cache = str(Path(tmp) / "numba-cache")  # cold now, warm after the first run (part 5 uses it too)
    cold = run_cli(path, cache)
    warm = min(run_cli(path, cache) for _ in range(2))
    print(f"1. balbot robust, 1000 samples x 20 s circle (fresh process): cold cache {cold:.2f} s, warm {warm:.2f} s")

    cfg = loads_config(text, "bench.toml")
    sc = cfg.scenario("circle")
    values = draw_samples(cfg.uncertainty, cfg.robot, 0, 20)
    laws = _laws(cfg, values)
    x0 = np.array([scenario_initial_state(dataclasses.replace(cfg, robot=law.robot), sc) for law in laws])
    from balbot_cli.pipeline import make_reference

    t0 = time.perf_counter()
    singles = [
        simulate(law=law, reference=make_reference(sc), x0=x0[i], duration=sc.duration, settings=cfg.simulation)
        for i, law in enumerate(laws)
    ]
    per_single = (time.perf_counter() - t0) / len(laws)
    spec = ReferenceSpec(kind=sc.reference, options=sc.options)
    simulate_batch(laws=laws[:1], reference=spec, x0=x0[:1], duration=sc.duration, settings=cfg.simulation)
    t0 = time.perf_counter()
    batch = simulate_batch(laws=laws, reference=spec, x0=x0, duration=sc.duration, settings=cfg.simulation)
    per_batch = (time.perf_counter() - t0) / len(laws)
    worst = 0.0
    for i, s in enumerate(singles):
        b = batch.metrics(i).as_dict()
        for k, v in s.metrics.as_dict().items():
            if isinstance(v, float):
                worst = max(worst, abs(b[k] - v) / max(1.0, abs(v)))
    loop_1000 = 1000 * per_single
    print(
        f"2. single run (solve_ivp) {1e3 * per_single:.1f} ms/run -> 1000 samples {loop_1000:.1f} s; "
        f"batch kernel {1e3 * per_batch:.2f} ms/run; warm balbot robust is {loop_1000 / warm:.0f}x faster "
        f"than the loop (kernel alone {per_single / per_batch:.0f}x); largest metric difference batch vs single "
        f"run (relative, 20 samples) {worst:.1e}"
    )

    from balbot_cli.analysis.batch_margins import tilt_margins_batch
    from balbot_cli.analysis.loops import tilt_loop
    from balbot_cli.analysis.margins import margins

    all_values = draw_samples(cfg.uncertainty, cfg.robot)
    robots = [law.robot for law in _laws(cfg, all_values)]
    t0 = time.perf_counter()
    tilt_margins_batch(robots, laws[0].gains)
    t_bm = time.perf_counter() - t0
    t0 = time.perf_counter()
    margins(tilt_loop(robots[0], laws[0].gains))
    t_one = time.perf_counter() - t0
    print(
        f"3. tilt-loop margins of 1000 samples at once {t_bm:.2f} s ({1e3 * t_bm / 1000:.2f} ms/sample); "
        f"the exact analysis {t_one:.2f} s per loop ({1000 * t_one:.0f} s for 1000)"
    )

    from balbot_cli.robust import RegionSettings, region_of_attraction

    law = law_from_config(cfg)
    region = RegionSettings(tilt_deg=(-60.0, 60.0), tilt_rate_deg_s=(-300.0, 300.0), points=(41, 41), duration=5.0)
    t0 = time.perf_counter()
    m = region_of_attraction(law, region, cfg.simulation)
    t_roa = time.perf_counter() - t0
    print(
        f"4. region of attraction 41 x 41 (5 s each, tau_max 6 N m) {t_roa:.2f} s, "
        f"{100 * m.fraction:.1f} % recovered, largest tilt from rest {m.max_tilt_at_rest_deg:.2f} deg"
    )

    def best(engine: str, n: int) -> float:
        times = []
        for _ in range(n):
            t0 = time.perf_counter()
            simulate_scenario(cfg, "circle", engine=engine)
            times.append(time.perf_counter() - t0)
        return min(times)

    t_scipy, t_comp = best("scipy", 5), best("compiled", 20)  # the kernel is loaded (part 2)
    t_pc = min(lean_python_control(cfg, law, sc, scenario_initial_state(cfg, sc)) for _ in range(3))
    print(
        f"5. one balbot simulate circle run, in-process (best of 5 / 20 / 3): scipy engine {t_scipy:.3f} s, "
        f"compiled engine {1e3 * t_comp:.1f} ms; lean python-control nlsys+interconnect {t_pc:.3f} s: "
        f"scipy {t_pc / t_scipy:.1f}x, compiled {t_pc / t_comp:.0f}x faster"
    )
    load = fresh_process_load(cache)
    print(
        f"   one-time cost in a fresh process, warm cache: import numba + find the cache entry "
        f"{load['probe']:.2f} s, load the kernel {load['first'] - load['second']:.2f} s "
        f"(first compiled run {load['first']:.2f} s, second {1e3 * load['second']:.1f} ms)"
    )
    cli = {}
    for _ in range(3):  # interleaved, best of 3
        for label, extra, where in (
            ("--engine scipy", ["--engine", "scipy"], cache),
            ("--engine compiled", ["--engine", "compiled"], cache),
            ("auto, warm cache", [], cache),
            ("auto, cold cache", [], str(Path(tmp) / "empty-cache")),
        ):
            cli[label] = min(cli.get(label, math.inf), run_simulate(where, *extra))
    print(
        "   balbot simulate circle as a fresh process (best of 3): "
        + ", ".join(f"{k} {v:.2f} s" for k, v in cli.items())
    )
    shutil.rmtree(tmp, ignore_errors=True)

    if args.dask:
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "bench.toml"
            path.write_text(text)
            t = run_cli(path, str(Path(tmp) / "c"), "--workers", "2")
            t = run_cli(path, str(Path(tmp) / "c"), "--workers", "2")
        print(f"6. the same sweep on a 2-worker LocalCluster (warm cache, start-up included) {t:.2f} s")
    bench_firmware_sweep()
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")


def bench_firmware_sweep() -> None:
    """Part 7: the firmware-faithful sweep, compiled, beside the loop of single firmware runs."""
    from balbot_cli.config import loads_config
    from balbot_cli.pipeline import make_reference, scenario_initial_state
    from balbot_cli.pipeline.robust import _laws
    from balbot_cli.robust import draw_samples
    from balbot_cli.simulation import simulate_firmware
    from balbot_cli.simulation.batch import ReferenceSpec
    from balbot_cli.simulation.firmware_batch import simulate_firmware_batch

    text = (ROOT / "examples" / "firmware.toml").read_text()
    unc = UNCERTAINTY.replace("samples = 1000", "samples = 200").replace('tau_max = "10%"\n', "")
    cfg = loads_config(text + unc, "firmware-bench.toml")  # (no tau_max: the motors limit the torque)
    sc = cfg.scenario("circle")
    values = draw_samples(cfg.uncertainty, cfg.robot, 0, 200)
    laws = _laws(cfg, values)
    x0 = np.array([scenario_initial_state(dataclasses.replace(cfg, robot=law.robot), sc) for law in laws])
    spec = ReferenceSpec(kind=sc.reference, options=sc.options)
    kw = dict(
        duration=sc.duration, settings=cfg.simulation, firmware=cfg.firmware, sensors=cfg.sensors, motor=cfg.motor
    )
    t0 = time.perf_counter()
    simulate_firmware_batch(laws=laws[:1], reference=spec, x0=x0[:1], **kw)  # load (or compile) the kernel
    t_load = time.perf_counter() - t0
    t0 = time.perf_counter()
    batch = simulate_firmware_batch(laws=laws, reference=spec, x0=x0, **kw)
    per_batch = (time.perf_counter() - t0) / len(laws)
    t0 = time.perf_counter()
    singles = [simulate_firmware(law=laws[i], reference=make_reference(sc), x0=x0[i], **kw) for i in range(5)]
    per_single = (time.perf_counter() - t0) / 5
    worst = 0.0
    for i, s in enumerate(singles):
        b = batch.metrics(i).as_dict()
        for k, v in s.metrics.as_dict().items():
            if isinstance(v, float):
                worst = max(worst, abs(b[k] - v) / max(1.0, abs(v)))
    print(
        f"7. firmware-faithful sweep, 200 samples x 20 s circle: compiled {1e3 * per_batch:.1f} ms/run "
        f"({len(laws) * per_batch:.1f} s; kernel load/compile first {t_load:.1f} s), single firmware run "
        f"{per_single:.2f} s/run ({len(laws) * per_single:.0f} s): {per_single / per_batch:.0f}x; largest metric "
        f"difference (relative, 5 samples) {worst:.1e}"
    )


if __name__ == "__main__":
    main()
