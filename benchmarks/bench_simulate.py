"""Benchmark: the 20 s circle run, balbot's simulator vs the obvious python-control way.

The python-control version joins the nonlinear plant and the controller as
``control.nlsys`` blocks with ``control.interconnect`` and runs
``control.input_output_response`` with the same solver (DOP853) and tolerances. It has
no events, so it integrates straight across the sgn(d_v) jumps.

Run:  python benchmarks/bench_simulate.py [--repeat N]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np


def balbot_run(cfg):
    from balbot_cli.pipeline import simulate_scenario

    return simulate_scenario(cfg, "circle")


def python_control_run(cfg):
    import control as ct

    from balbot_cli.controller import control_torques
    from balbot_cli.model import dynamics
    from balbot_cli.pipeline import law_from_config, make_reference, scenario_initial_state

    scen = cfg.scenario("circle")
    law = law_from_config(cfg)
    ref = make_reference(scen)
    states = [f"s{i}" for i in range(8)]
    plant = ct.nlsys(
        lambda t, x, u, params: dynamics(x, u, law.robot),
        lambda t, x, u, params: x,
        inputs=["tau1", "tau2"],
        outputs=states,
        states=8,
        name="robot",
    )
    controller = ct.nlsys(
        None,
        lambda t, x, u, params: control_torques(u, ref(t), law).tau,
        inputs=states,
        outputs=["tau1", "tau2"],
        name="controller",
    )
    loop = ct.interconnect([plant, controller], inputs=[], outputs=states, name="loop")
    t = np.arange(0.0, scen.duration + 1e-9, cfg.simulation.output_dt)
    x0 = scenario_initial_state(cfg, scen)
    resp = ct.input_output_response(
        loop,
        t,
        0,
        x0,
        solve_ivp_method=cfg.simulation.method,
        solve_ivp_kwargs={"rtol": cfg.simulation.rtol, "atol": cfg.simulation.atol},
    )
    return resp


def best_of(fn, repeat):
    times = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from balbot_cli.config import load_config

    cfg = load_config(None)
    tb, res = best_of(lambda: balbot_run(cfg), args.repeat)
    tc, resp = best_of(lambda: python_control_run(cfg), args.repeat)
    diff = np.max(np.abs(resp.states.T[-1, :2] - res.states[-1, :2]))
    print(f"machine: {platform.machine()} {platform.processor() or ''} python {platform.python_version()}")
    print(f"tolerances: rtol {cfg.simulation.rtol:g}, atol {cfg.simulation.atol:g}, {cfg.simulation.method}")
    print(f"balbot simulate_scenario(circle): {tb * 1e3:8.1f} ms  ({res.nfev} rhs evaluations)")
    print(f"python-control interconnect     : {tc * 1e3:8.1f} ms")
    print(f"speed-up: {tc / tb:.1f}x; final position difference {diff:.2e} m")


if __name__ == "__main__":
    main()
