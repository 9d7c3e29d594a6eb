"""``balbot robust``: sample semantics, reproducibility, batch = single run, fragile vs robust, region."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest
from scipy import stats
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.config import default_config_text, loads_config
from balbot_cli.gate.robust_checks import sample_verdicts
from balbot_cli.gate.robust_summary import robust_summary
from balbot_cli.pipeline import law_from_config, simulate_scenario
from balbot_cli.pipeline.robust import run_robust, sample_config
from balbot_cli.robust import (
    Normal,
    RegionSettings,
    Relative,
    Uncertainty,
    Uniform,
    draw_samples,
    region_of_attraction,
    wilson_interval,
)
from balbot_cli.simulation import SimulationSettings

BASE = default_config_text()
NO_REQUIREMENTS = BASE[: BASE.index("\n[requirements]")] + "\n"


def config(uncertainty: str, *, requirements: str = "", poles: str | None = None, extra: str = ""):
    text = BASE if not requirements else NO_REQUIREMENTS + "\n[requirements]\n" + requirements + "\n"
    if poles is not None:
        text = text.replace("poles = [-4.0, -6.0, -8.0]", f"poles = {poles}")
    return loads_config(text + "\n[uncertainty]\n" + uncertainty + "\n" + extra, "test.toml")


# --- the sample semantics ------------------------------------------------------------


def test_empirical_distributions_match_the_declared_ones():
    """ "20%" is uniform on [0.8, 1.2] x nominal, {normal = "5%"} has sd 5 % of nominal,
    {uniform = [a, b]} is uniform on [a, b]: Kolmogorov-Smirnov against each (4000 draws)."""
    cfg = config('samples = 4000\nseed = 7\nm0 = "20%"\nJy = { normal = "5%" }\nr = { uniform = [0.098, 0.102] }')
    unc = cfg.uncertainty
    assert unc.parameters == (
        ("m0", Relative(fraction=0.2)),
        ("Jy", Normal(fraction=0.05)),
        ("r", Uniform(low=0.098, high=0.102)),
    )
    v = draw_samples(unc, cfg.robot)
    m0, jy, r = v[:, 0], v[:, 1], v[:, 2]
    assert stats.kstest(m0, stats.uniform(loc=0.8 * 8.0, scale=0.4 * 8.0).cdf).pvalue > 1e-3
    assert stats.kstest(jy, stats.norm(loc=0.255, scale=0.05 * 0.255).cdf).pvalue > 1e-3
    assert stats.kstest(r, stats.uniform(loc=0.098, scale=0.004).cdf).pvalue > 1e-3
    assert m0.min() >= 6.4 and m0.max() <= 9.6 and r.min() >= 0.098 and r.max() <= 0.102
    # the KS test can tell a wrong distribution apart at this size
    assert stats.kstest(m0, stats.uniform(loc=0.9 * 8.0, scale=0.2 * 8.0).cdf).pvalue < 1e-6


def test_normal_is_truncated_to_physical_values():
    """A wide normal on l is redrawn below zero: every value positive, the shape above
    zero that of the normal conditioned on l > 0."""
    cfg = config('samples = 3000\nseed = 2\nl = { normal = "80%" }')
    l = draw_samples(cfg.uncertainty, cfg.robot)[:, 0]
    assert l.min() > 0
    nom, sd = 0.3, 0.8 * 0.3
    trunc = stats.truncnorm(a=(0 - nom) / sd, b=np.inf, loc=nom, scale=sd)
    assert stats.kstest(l, trunc.cdf).pvalue > 1e-3


def test_inertia_triangle_inequality_holds_for_every_sample():
    cfg = config('samples = 500\nseed = 4\nJx = "60%"\nJy = "60%"\nJz = "60%"')
    v = draw_samples(cfg.uncertainty, cfg.robot)
    jx, jy, jz = v.T
    assert np.all(jx <= jy + jz) and np.all(jy <= jx + jz) and np.all(jz <= jx + jy)


def test_draw_is_seeded_per_sample():
    """Sample i is the same whatever the number of samples or where a chunk starts."""
    unc = Uncertainty(samples=50, seed=11, parameters=(("m0", Relative(fraction=0.2)), ("l", Normal(fraction=0.1))))
    robot = loads_config(BASE).robot
    whole = draw_samples(unc, robot)
    parts = np.concatenate([draw_samples(unc, robot, a, min(a + 7, 50)) for a in range(0, 50, 7)])
    np.testing.assert_array_equal(whole, parts)
    np.testing.assert_array_equal(draw_samples(dataclasses.replace(unc, samples=20), robot), whole[:20])
    other = draw_samples(dataclasses.replace(unc, seed=12), robot)
    assert not np.array_equal(other, whole)


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ('m0 = "20"', 'expected a percentage such as "20%"'),
        ('m0 = "150%"', "in (0%, 100%)"),
        ("r = { uniform = [0.102, 0.098] }", "0.001 <= low < high <= 5 (r in m)"),
        ("m0 = { uniform = [1.0, 1e300] }", "0.01 <= low < high <= 1000 (m0 in kg)"),
        ('r = { gauss = "5%" }', "uniform = [low, high]"),
        ('tau_max = "10%"', "robot.tau_max is not set"),
        ('m1 = "10%"', "unknown key"),
        ("samples = 0", "whole number in [1,"),
    ],
)
def test_bad_uncertainty_entries_are_one_line_errors(tmp_path, entry, message):
    p = tmp_path / "u.toml"
    p.write_text(BASE + "\n[uncertainty]\n" + entry + "\n")
    r = CliRunner().invoke(app, ["robust", "-c", str(p)])
    assert r.exit_code == 2
    assert message in r.output and r.output.count("\n") == 1 and "Traceback" not in r.output


def test_wilson_interval():
    """Against the closed form of the Wilson score interval and its edge cases."""
    lo, hi = wilson_interval(0, 100)
    assert lo == 0.0 and math.isclose(hi, 1.96**2 / (100 + 1.96**2), rel_tol=1e-3)
    lo, hi = wilson_interval(100, 100)
    assert hi == 1.0 and math.isclose(lo, 100 / (100 + 1.96**2), rel_tol=1e-3)
    lo, hi = wilson_interval(50, 100)
    assert math.isclose(lo, 0.4038, abs_tol=1e-4) and math.isclose(hi, 0.5962, abs_tol=1e-4)


# --- the sweep -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sweep():
    text = BASE.replace("# tau_max = 6.0", "tau_max = 1.3")
    text += '\n[uncertainty]\nsamples = 24\nseed = 5\nm0 = "20%"\nl = "10%"\nJy = { normal = "5%" }\ntau_max = "10%"\n'
    c = loads_config(text, "sweep.toml")
    return run_robust(c, chunk=10)


@pytest.mark.slow
def test_sweep_is_reproducible_and_chunk_independent(sweep):
    again = run_robust(sweep.config, chunk=7)
    np.testing.assert_array_equal(again.values, sweep.values)
    for name in sweep.runs:
        np.testing.assert_array_equal(again.runs[name].table, sweep.runs[name].table)
    np.testing.assert_array_equal(again.margins.values, sweep.margins.values)
    assert robust_summary(again) == robust_summary(sweep)  # no wall-clock time in the result


@pytest.mark.slow
def test_exported_sample_reproduces_the_batch_result(sweep):
    """batch = single run: the exported config of random samples pins the sweep's engine, so `balbot
    simulate` on it gives the sweep's metrics to 1e-9; scipy's solve_ivp on it, to 1e-6."""
    rng = np.random.default_rng(0)
    saturated = 0
    for k in rng.choice(sweep.samples, size=4, replace=False):
        cfg_k = loads_config(sample_config(sweep, int(k)), f"sample-{k}.toml")
        assert cfg_k.uncertainty is None and cfg_k.simulation.engine == "compiled"
        assert law_from_config(cfg_k).gains == sweep.law.gains  # the nominal controller
        for name, res in sweep.runs.items():
            batch = res.metrics(int(k)).as_dict()
            for engine, tol in (("compiled", 1e-9), ("scipy", 1e-6)):
                single = simulate_scenario(cfg_k, name, engine=engine if engine == "scipy" else None).metrics.as_dict()
                assert batch["fell"] == single["fell"] and batch["switches"] == single["switches"]
                for key, sv in single.items():
                    if isinstance(sv, float):
                        assert abs(batch[key] - sv) <= tol * max(1.0, abs(sv)), (k, name, engine, key, batch[key], sv)
                    else:
                        assert batch[key] == sv, (k, name, key)
            saturated += single["saturated_time"] > 0
    assert saturated > 0  # the torque limit is active in some of them


@pytest.mark.slow
def test_a_fragile_design_fails_on_some_robots_and_a_robust_one_on_none():
    req = "max_tilt_deg = 30.0"
    fragile = run_robust(
        config('samples = 30\nseed = 1\nl = "40%"\nm0 = "30%"', requirements=req, poles="[-1.0, -1.5, -2.0]")
    )
    s = robust_summary(fragile)
    assert s.fraction is not None and 0.0 < s.fraction < 1.0
    assert s.correlations and s.correlations[0].parameter in ("l", "m0")
    assert any(r.requirement.endswith("stays_upright") and r.fraction_failing > 0 for r in s.requirements)
    robust = run_robust(config('samples = 30\nseed = 1\nl = "10%"\nm0 = "10%"', requirements=req))
    s = robust_summary(robust)
    assert s.fraction == 1.0 and s.correlations == ()
    assert s.confidence_95.high == 1.0 and s.confidence_95.low < 1.0


def test_sample_verdicts_are_the_checks_of_balbot_check(sweep):
    """The nominal robot run through the sweep's path passes/fails exactly what `balbot check` says."""
    v = sample_verdicts(sweep)
    assert v.failed.shape == (sweep.samples, len(v.labels))
    assert any(lab.startswith("tilt_loop:") for lab in v.labels)  # margins were checked
    assert any(lab.startswith("scenario:circle:") for lab in v.labels)


def test_region_of_attraction_grows_with_the_torque_limit():
    cfg = loads_config(BASE)
    law = law_from_config(cfg)
    region = RegionSettings(tilt_deg=(-50.0, 50.0), tilt_rate_deg_s=(-150.0, 150.0), points=(11, 9), duration=4.0)
    settings = SimulationSettings(fall_deg=60.0)
    maps = []
    for tau in (1.5, 3.0):
        law_t = dataclasses.replace(law, robot=dataclasses.replace(law.robot, tau_max=tau))
        maps.append(region_of_attraction(law_t, region, settings))
    small, large = maps
    assert np.all(large.recovered >= small.recovered)  # every start recovered with 1.5 N m is with 3 N m
    assert large.recovered.sum() > small.recovered.sum()
    assert large.max_tilt_at_rest_deg > small.max_tilt_at_rest_deg + 1.0
    assert small.recovered[len(small.tilt_rate_deg_s) // 2, len(small.tilt_deg) // 2]  # upright at rest
    assert not small.recovered.all()


@pytest.mark.slow
def test_robust_command_writes_json_csv_and_a_sample(tmp_path):
    p = tmp_path / "r.toml"
    p.write_text(
        NO_REQUIREMENTS.replace("# tau_max = 6.0", "tau_max = 6.0")
        + "\n[requirements]\nmax_tilt_deg = 11.0\nmin_robust_fraction = 0.99\nmin_recoverable_tilt_deg = 5.0\n"
        + '\n[uncertainty]\nsamples = 12\nseed = 2\nm0 = "20%"\n'
        + "\n[robust.region]\npoints = [5, 3]\nduration = 2.0\n"
    )
    out = tmp_path / "out"
    r = CliRunner().invoke(app, ["robust", "-c", str(p), "--out", str(out)])
    assert r.exit_code == 1, r.output  # some robots tilt beyond 11 degrees: fraction < 0.99
    assert "FAIL  min_robust_fraction" in r.output and "PASS  min_recoverable_tilt_deg" in r.output
    data = json.loads((out / "robust.json").read_text())
    assert data["format"] == "balbot-robust/1" and data["samples"] == 12
    assert 0 < data["fraction"] < 1
    rows = (out / "samples.csv").read_text().splitlines()
    assert len(rows) == 13 and rows[0].startswith("sample,m0,passed,failed,circle.max_tilt_deg")
    r2 = CliRunner().invoke(app, ["robust", "-c", str(p), "--json", "--no-region", "-n", "5"])
    assert json.loads(r2.output)["samples"] == 5
    r3 = CliRunner().invoke(app, ["robust", "-c", str(p), "--out", str(out), "--export-sample", "3"])
    assert r3.exit_code == 0, r3.output
    assert (out / "sample-3.toml").exists() and r3.stdout == f"wrote {out}/sample-3.toml\n"
    row = next(line for line in rows if line.startswith("3,")).split(",")
    said = "meets every requirement" if row[2] == "1" else "fails "
    assert r3.stderr.startswith("balbot: sample 3 (m0 = ") and said in r3.stderr  # what the sweep said of it


@pytest.mark.slow
def test_firmware_config_runs_the_firmware_loop_per_sample():
    """With [firmware] each sample runs the firmware-faithful loop (compiled): what `balbot
    simulate` runs on the exported sample, to 1e-6 in every metric."""
    from pathlib import Path

    from test_batch import assert_metrics_close

    text = (Path(__file__).parents[1] / "examples" / "firmware.toml").read_text()
    text = text[: text.index("\n[scenarios.line]")] + text[text.index("\n[requirements]") :]  # one scenario
    text = text.replace("duration = 20.0", "duration = 3.0")
    cfg = loads_config(text + '\n[uncertainty]\nsamples = 2\nseed = 3\nl = "10%"\n', "fw.toml")
    assert cfg.firmware is not None
    run = run_robust(cfg, region=False)
    assert run.model == "firmware" and robust_summary(run).model == "firmware"
    cfg_1 = loads_config(sample_config(run, 1), "sample-1.toml")
    for name, res in run.runs.items():
        assert_metrics_close(res.metrics(1), simulate_scenario(cfg_1, name).metrics, name)


def test_exported_sample_of_an_lqr_design_keeps_the_nominal_gains():
    text = BASE.replace("poles = [-4.0, -6.0, -8.0]", "lqr = { q = [100.0, 1.0, 10.0], r = 1.0 }")
    cfg = loads_config(text + '\n[uncertainty]\nsamples = 2\nm0 = "30%"\n', "lqr.toml")
    run = run_robust(cfg, region=False)
    exported = loads_config(sample_config(run, 0), "s.toml")
    assert law_from_config(exported).gains == law_from_config(cfg).gains
    assert exported.robot.m0 == run.values[0, 0]


@pytest.mark.slow
def test_check_gates_on_the_robust_requirements(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(
        BASE.replace("# tau_max = 6.0", "tau_max = 6.0").replace(
            "\n[requirements.regression]",
            "min_robust_fraction = 0.5\nmin_recoverable_tilt_deg = 89.0\n\n[requirements.regression]",
        )
        + '\n[uncertainty]\nsamples = 8\nseed = 1\nm0 = "10%"\n'
    )
    r = CliRunner().invoke(app, ["check", "-c", str(p)])
    assert r.exit_code == 1
    assert "PASS  robust: min_robust_fraction" in r.output
    assert "FAIL  robust: min_recoverable_tilt_deg" in r.output  # below the fall limit of 60 degrees
    bad = tmp_path / "bad.toml"
    bad.write_text(
        BASE.replace("\n[requirements.regression]", "min_robust_fraction = 0.5\n\n[requirements.regression]")
    )
    r = CliRunner().invoke(app, ["check", "-c", str(bad)])
    assert r.exit_code == 2 and "needs an [uncertainty] table" in r.output


@pytest.mark.slow
def test_check_report_runs_the_sweep_once(tmp_path, monkeypatch):
    """``balbot check --report`` with robust requirements: one sweep (and one region map)
    serves the gate and the report's robustness section, and both show the same verdict."""
    from balbot_cli.pipeline import robust as robust_mod

    sweeps, maps = [], []
    real_chunk, real_map = robust_mod.run_chunk, robust_mod.region_of_attraction

    def chunk(config, start, stop, margins):
        if start == 0:  # the first chunk of a sweep
            sweeps.append(config.uncertainty.samples)
        return real_chunk(config, start, stop, margins)

    def region(*args, **kwargs):
        maps.append(1)
        return real_map(*args, **kwargs)

    monkeypatch.setattr(robust_mod, "run_chunk", chunk)
    monkeypatch.setattr(robust_mod, "region_of_attraction", region)
    p = tmp_path / "c.toml"
    p.write_text(
        BASE.replace("# tau_max = 6.0", "tau_max = 6.0").replace(
            "\n[requirements.regression]",
            "min_robust_fraction = 0.5\nmin_recoverable_tilt_deg = 10.0\n\n[requirements.regression]",
        )
        + '\n[uncertainty]\nsamples = 12\nseed = 3\nm0 = "10%"\n'
        + "\n[robust.region]\npoints = [5, 4]\nduration = 2.0\n"
    )
    out = tmp_path / "r.html"
    r = CliRunner().invoke(app, ["check", "-c", str(p), "--report", str(out)], env={"SOURCE_DATE_EPOCH": "1700000000"})
    assert r.exit_code in (0, 1), r.output
    assert sweeps == [12] and len(maps) == 1
    assert "robust: min_robust_fraction" in r.output and "robust: min_recoverable_tilt_deg" in r.output
    html = out.read_text()
    assert 'id="robustness"' in html and 'id="fig-rob-region"' in html
    assert html.count("min_robust_fraction") >= 1
    sweeps.clear(), maps.clear()
    r = CliRunner().invoke(app, ["check", "-c", str(p)])  # the gate alone: one sweep too
    assert sweeps == [12] and len(maps) == 1


def test_robust_requirement_boundary():
    from balbot_cli.config import Requirements
    from balbot_cli.gate.robust_summary import Confidence, RobustSummary
    from balbot_cli.gate.verdict import RecoverableTilt, Robustness, robust_checks

    summ = RobustSummary(
        config="c", samples=10, seed=1, parameters=(), model="continuous", margins_checked=False,
        sampled_loops_checked=False, sampled_loops_skipped=False, passed=9, fraction=0.9,
        confidence_95=Confidence(low=0.6, high=0.98), solver_failures=0, requirements=(), worst=(), correlations=(),
        region=None,
    )  # fmt: skip
    evidence = Robustness(summary=summ)
    (c,) = robust_checks(Requirements.of(min_robust_fraction=0.9), evidence)
    assert c.passed  # equality holds
    (c,) = robust_checks(Requirements.of(min_robust_fraction=0.9000001), evidence)
    assert not c.passed
    tilt = Robustness(recoverable=RecoverableTilt(max_tilt_at_rest_deg=20.0, at_fall_limit=False, fall_deg=60.0))
    (c,) = robust_checks(Requirements.of(min_recoverable_tilt_deg=20.0), tilt)
    assert c.passed and c.value == 20.0
    (c,) = robust_checks(Requirements.of(min_recoverable_tilt_deg=20.000001), tilt)
    assert not c.passed


@pytest.mark.slow
def test_report_has_a_robustness_section(tmp_path):
    p = tmp_path / "rep.toml"
    p.write_text(
        NO_REQUIREMENTS.replace("# tau_max = 6.0", "tau_max = 6.0")
        + "\n[requirements]\nmax_tilt_deg = 11.0\n"
        + '\n[uncertainty]\nsamples = 20\nseed = 2\nm0 = "20%"\nl = "10%"\n'
        + "\n[robust.region]\npoints = [6, 5]\nduration = 2.0\n"
    )
    out = tmp_path / "r.html"
    r = CliRunner().invoke(app, ["report", "-c", str(p), "--out", str(out)], env={"SOURCE_DATE_EPOCH": "1700000000"})
    assert r.exit_code == 0, r.output
    html = out.read_text()
    assert 'id="robustness"' in html and "Region of attraction" in html
    for fig in ("fig-rob-hist", "fig-rob-scatter", "fig-rob-region"):
        assert f'id="{fig}"' in html


# --- the firmware model's keys vary too ([uncertainty.motor|sensors|firmware]) ---------


def _firmware_text(duration: float = 20.0) -> str:
    from pathlib import Path

    text = (Path(__file__).parents[1] / "examples" / "firmware.toml").read_text()
    text = text[: text.index("\n[scenarios.line]")] + text[text.index("\n[requirements]") :]  # one scenario
    return text.replace("duration = 20.0", f"duration = {duration}")


def test_firmware_model_keys_follow_their_declared_distributions():
    """kt "10%" is uniform on [0.9, 1.1] x 0.5; a zero-nominal bias takes absolute bounds, of
    either sign; a normal delay is truncated to the range the config accepts ([0, 200 Ts])."""
    unc_text = (
        "\n[uncertainty]\nsamples = 3000\nseed = 5\n"
        '[uncertainty.motor]\nkt = "10%"\n'
        "[uncertainty.sensors]\ngyro_bias_dps = { uniform = [-0.5, 0.5] }\n"
        '[uncertainty.firmware]\ndelay = { normal = "90%" }\n'
    )
    cfg = loads_config(_firmware_text() + unc_text, "fw.toml")
    unc = cfg.uncertainty
    assert unc.names == ("motor.kt", "sensors.gyro_bias_dps", "firmware.delay")
    v = draw_samples(unc, cfg.robot)
    kt, bias, delay = v.T
    assert stats.kstest(kt, stats.uniform(loc=0.45, scale=0.1).cdf).pvalue > 1e-3
    assert stats.kstest(bias, stats.uniform(loc=-0.5, scale=1.0).cdf).pvalue > 1e-3
    assert bias.min() < 0 < bias.max()
    nom, sd = 0.002, 0.9 * 0.002
    trunc = stats.truncnorm(a=(0 - nom) / sd, b=(2.0 - nom) / sd, loc=nom, scale=sd)
    assert delay.min() >= 0 and stats.kstest(delay, trunc.cdf).pvalue > 1e-3
    # and the KS test tells the untruncated normal apart
    assert stats.kstest(delay, stats.norm(loc=nom, scale=sd).cdf).pvalue < 1e-6


@pytest.mark.parametrize(
    ("tables", "entry", "message"),
    [
        ("", '[uncertainty.motor]\nkt = "10%"', "needs a [firmware] table"),
        ("firmware", '[uncertainty.motor]\nkt = "10%"', "[motor] is not set"),
        ("firmware", '[uncertainty.sensors]\ngyro_bias_dps = "10%"', "nominal sensors.gyro_bias_dps is 0"),
        ("firmware", "[uncertainty.firmware]\ndelay = { uniform = [0.0, 5.0] }", "0 <= low < high <= 2"),
        ("firmware", '[uncertainty.firmware]\nsample_time = "10%"', "unknown key"),
        ("firmware", '[uncertainty.motors]\nkt = "10%"', "unknown table"),
    ],
)
def test_bad_firmware_uncertainty_entries_are_one_line_errors(tmp_path, tables, entry, message):
    text = BASE if not tables else BASE + "\n[firmware]\nsample_time = 0.01\n"
    p = tmp_path / "u.toml"
    p.write_text(text + "\n[uncertainty]\nsamples = 3\n" + entry + "\n")
    r = CliRunner().invoke(app, ["robust", "-c", str(p), "--no-region"])
    assert r.exit_code == 2, r.output
    assert message in r.output and r.output.count("\n") == 1 and "Traceback" not in r.output


@pytest.mark.slow
def test_firmware_model_samples_run_their_own_values_and_export_them():
    """Each sample's motor, sensor and delay values reach its firmware-faithful run: the
    exported config of a sample carries them and `balbot simulate` reproduces its metrics
    (to 1e-6, the compiled firmware loop against the single run); a sample with a
    different delay gives different metrics than the nominal."""
    from test_batch import assert_metrics_close

    unc_text = (
        "\n[uncertainty]\nsamples = 2\nseed = 8\n"
        "[uncertainty.motor]\nkt = { uniform = [0.2, 0.25] }\n"
        "[uncertainty.sensors]\ngyro_bias_dps = { uniform = [1.0, 2.0] }\n"
        "[uncertainty.firmware]\ndelay = { uniform = [0.006, 0.009] }\n"
    )
    text = _firmware_text(duration=3.0)
    cfg = loads_config(text + unc_text, "fw.toml")
    run = run_robust(cfg, region=False)
    nominal = simulate_scenario(loads_config(text, "nominal.toml"), "circle").metrics
    for k in range(2):
        exported = sample_config(run, k)
        cfg_k = loads_config(exported, f"sample-{k}.toml")
        kt, bias, delay = run.values[k]
        assert cfg_k.motor.kt == kt and cfg_k.firmware.delay == delay
        assert cfg_k.sensors.gyro_bias == math.radians(bias)
        assert cfg_k.sensors.tilt_noise == cfg.sensors.tilt_noise  # what does not vary stays
        m = simulate_scenario(cfg_k, "circle").metrics
        assert_metrics_close(run.runs["circle"].metrics(k), m, "circle")
        assert abs(m.max_tilt_deg - nominal.max_tilt_deg) > 1e-3


def test_samples_stay_inside_the_ranges_the_config_accepts():
    """A relative spread around a nominal near the edge of [robot] m0's range (0.01..1000 kg)
    is conditioned on that range: uniform on [720, 1000] for 900 kg +/- 20 %, so every
    sample's exported config loads."""
    text = BASE.replace("m0 = 8.0", "m0 = 900.0")
    cfg = loads_config(text + '\n[uncertainty]\nsamples = 2000\nseed = 3\nm0 = "20%"\n', "big.toml")
    m0 = draw_samples(cfg.uncertainty, cfg.robot)[:, 0]
    assert m0.max() <= 1000.0 and m0.min() >= 720.0
    assert stats.kstest(m0, stats.uniform(loc=720.0, scale=280.0).cdf).pvalue > 1e-3


EXTREME_ENTRIES = [
    f"{key} = {value}"
    for key in ("m0", "Jx", "l", "r", "g")
    for value in (
        '"1e-300%"',
        '"99.99999999%"',
        '"nan%"',
        '"inf%"',
        '{ normal = "99.9%" }',
        "{ uniform = [1e-300, 1e-299] }",
        "{ uniform = [1e299, 1e300] }",
        "{ uniform = [0.001, inf] }",
        "{ uniform = [nan, 1.0] }",
    )
] + [
    "samples = 1e300",
    "samples = nan",
    "seed = -1",
    "seed = 1e300",
    "seed = 1.5",
    "[uncertainty.motor]\nkt = { uniform = [1e-300, 1e300] }",
]


@pytest.mark.slow
@pytest.mark.parametrize("entry", EXTREME_ENTRIES)
def test_extreme_uncertainty_entries_end_cleanly(tmp_path, entry):
    """Like the config fuzz (tests/test_fuzz_config.py): every extreme [uncertainty] entry ends in exit 0, 1
    or 2, never a traceback, and an exit 2 is one line."""
    p = tmp_path / "u.toml"
    head = "samples = 2\n" if not entry.startswith("samples") else ""
    p.write_text(NO_REQUIREMENTS + "\n[uncertainty]\n" + head + entry + "\n")
    r = CliRunner().invoke(app, ["robust", "-c", str(p), "--no-region", "--json"])
    assert r.exit_code in (0, 1, 2), (entry, r.output, r.exception)
    assert r.exception is None or isinstance(r.exception, SystemExit), (entry, r.exception)
    if r.exit_code == 2:
        assert r.output.count("\n") == 1 and r.output.startswith("balbot: error:"), (entry, r.output)


@pytest.mark.slow
def test_a_tilt_recovered_up_to_the_fall_limit_is_reported_as_that_limit():
    """Without a torque limit the example robot recovers from any tilt below the fall limit:
    the bisection ends at the limit, and the map says so (the number is the limit's, not the
    robot's); under a small torque limit it does not."""
    from balbot_cli.robust import reaches_fall_limit

    region = RegionSettings(tilt_deg=(-20.0, 20.0), tilt_rate_deg_s=(-50.0, 50.0), points=(3, 3), duration=3.0)
    law = law_from_config(loads_config(BASE))
    for fall in (30.0, 45.0):
        m = region_of_attraction(law, region, SimulationSettings(fall_deg=fall))
        assert m.at_fall_limit and fall - 0.01 <= m.max_tilt_at_rest_deg < fall
    weak = dataclasses.replace(law, robot=dataclasses.replace(law.robot, tau_max=1.0))
    m = region_of_attraction(weak, region, SimulationSettings(fall_deg=45.0))
    assert not m.at_fall_limit and m.max_tilt_at_rest_deg < 44.0
    assert not reaches_fall_limit(m.max_tilt_at_rest_deg, 45.0)


@pytest.mark.slow
def test_firmware_samples_are_gated_on_their_own_sampled_loops():
    """With [firmware] and loop limits each sample's sampled loops (ZOH at Ts, its own delay,
    the velocity filter and the measurement path) are checked, as `balbot check` checks the nominal robot: a delay spread towards the
    delay margin (~0.06 s) fails some samples on the sampled loop's phase margin only, and
    each sample's sampled figures equal the full analysis of its exported config."""
    from balbot_cli.analysis import analyze_loop, firmware_tilt_loop
    from balbot_cli.pipeline import firmware_model_of, summarize
    from balbot_cli.pipeline.run import run_pipeline

    text = _firmware_text(duration=2.0)
    text = text.replace("min_phase_margin_deg = 35.0", "min_phase_margin_deg = 30.0")
    for key in ("max_tilt_deg", "max_final_error", "max_settling_time", "max_torque"):
        text = "\n".join(line for line in text.splitlines() if not line.startswith(key)) + "\n"
    unc = "\n[uncertainty]\nsamples = 6\nseed = 4\n[uncertainty.firmware]\ndelay = { uniform = [0.0, 0.04] }\n"
    cfg = loads_config(text + unc, "fw.toml")
    run = run_robust(cfg, region=False)
    assert run.sampled is not None and len(run.sampled) == 6
    verdicts = sample_verdicts(run)
    label = "tilt_loop_sampled: min_phase_margin_deg"
    col = verdicts.failed[:, verdicts.labels.index(label)]
    delays = run.values[:, 0]
    pm = [s.tilt_loop_sampled.phase_margin_deg for s in run.sampled]
    # the independent figure: the exact analysis of the firmware's sampled loop at each delay
    law = law_from_config(cfg)
    for d, p in zip(delays, pm, strict=True):
        fw = firmware_model_of(cfg, 0.01, float(d))
        assert p == analyze_loop(firmware_tilt_loop(law.robot, law.gains, fw)).margins.phase_margin_deg
    assert np.array_equal(col, np.array(pm) < 30.0) and 0 < col.sum() < 6
    assert not verdicts.failed[:, verdicts.labels.index("tilt_loop: min_phase_margin_deg")].any()
    summary = robust_summary(run)
    assert summary.sampled_loops_checked
    worst = {w.metric: w for w in summary.worst if w.scope == "tilt_loop_sampled"}
    assert worst["phase_margin_deg"].sample == int(np.argmin(pm)) and worst["phase_margin_deg"].value == min(pm)
    k = int(np.argmax(delays))
    s_k = summarize(run_pipeline(loads_config(sample_config(run, k), "k.toml"), cascade=False, loci=False))
    assert s_k.tilt_loop_sampled is not None and s_k.tilt_loop_sampled.phase_margin_deg == pm[k]


def _counting_samples(monkeypatch) -> list[int]:
    """The number of robots each evaluation of the sweep runs (the nominal one included)."""
    from balbot_cli.pipeline import robust as robust_mod

    rows: list[int] = []
    real = robust_mod.evaluate_values

    def counted(config, values, start, margins):
        rows.append(int(values.shape[0]))
        return real(config, values, start, margins)

    monkeypatch.setattr(robust_mod, "evaluate_values", counted)
    return rows


@pytest.mark.slow
def test_export_sample_checks_the_index_first_and_runs_that_sample_alone(tmp_path, monkeypatch):
    p = tmp_path / "r.toml"
    p.write_text(BASE + '\n[uncertainty]\nsamples = 40\nseed = 2\nm0 = "20%"\n', encoding="utf-8")
    rows = _counting_samples(monkeypatch)
    r = CliRunner().invoke(app, ["robust", "-c", str(p), "--export-sample", "40"])
    assert r.exit_code == 2 and rows == []  # refused before anything ran
    assert r.stderr == "balbot: error: --export-sample 40: expected a sample index in [0, 39] (40 samples)\n"
    r = CliRunner().invoke(app, ["robust", "-c", str(p), "--export-sample", "12", "-n", "10"])
    assert r.exit_code == 2 and "[0, 9] (10 samples)" in r.stderr and rows == []
    r = CliRunner().invoke(app, ["robust", "-c", str(p), "--export-sample", "37"])
    assert r.exit_code == 0, r.output
    assert rows == [1]  # one robot: sample 37, not the sweep (nor the nominal robot)
    whole = run_robust(loads_config(p.read_text(), str(p)), region=False)
    assert r.stdout == sample_config(whole, 37)  # the robot sample 37 is in the whole sweep


@pytest.mark.slow
def test_an_exported_sample_in_another_folder_still_finds_its_waypoint_file(tmp_path):
    """--export-sample K --out DIR writes the config into DIR: a waypoint file named relative
    to the config's folder is renamed relative to DIR, so that the sample's config loads
    there with the same path (it was refused: 'cannot read'); to stdout it is absolute."""
    text = BASE[: BASE.index("\n[scenarios.circle]")] + "\n" + BASE[BASE.index("\n[requirements]") :]
    text += (
        '\n[scenarios.route]\nreference = "waypoints"\nfile = "route.csv"  # the route\n'
        "initial = { x = 0.0, y = 0.0 }\nduration = 2.0\n"
        '\n[uncertainty]\nsamples = 4\nseed = 2\nm0 = "20%"\n'
    )
    (tmp_path / "cfg").mkdir()
    (tmp_path / "cfg" / "r.toml").write_text(text, encoding="utf-8")
    (tmp_path / "cfg" / "route.csv").write_text("t,x,y\n0,0,0\n2,1,0\n", encoding="utf-8")
    out = tmp_path / "out"
    r = CliRunner().invoke(
        app, ["robust", "-c", str(tmp_path / "cfg" / "r.toml"), "--out", str(out), "--export-sample", "1"]
    )
    assert r.exit_code == 0, r.output
    written = (out / "sample-1.toml").read_text(encoding="utf-8")
    assert 'file = "../cfg/route.csv"  # the route' in written
    sample = loads_config(written, str(out / "sample-1.toml"), out)
    assert sample.scenario("route").opt("points") == ((0.0, 0.0, 0.0), (2.0, 1.0, 0.0))
    r = CliRunner().invoke(app, ["robust", "-c", str(tmp_path / "cfg" / "r.toml"), "--export-sample", "1"])
    assert f'file = "{(tmp_path / "cfg" / "route.csv").resolve().as_posix()}"' in r.stdout


def _sweep_text(tmp_path, requirements: str) -> tuple[str, dict]:
    p = tmp_path / "r.toml"
    text = (
        NO_REQUIREMENTS + "\n[requirements]\n" + requirements + '\n[uncertainty]\nsamples = 20\nseed = 3\nm0 = "20%"\n'
    )
    p.write_text(text, encoding="utf-8")
    r = CliRunner().invoke(app, ["robust", "-c", str(p), "--no-region"])
    j = CliRunner().invoke(app, ["robust", "-c", str(p), "--no-region", "--json"])
    return r.stdout, json.loads(j.stdout)


@pytest.mark.slow
def test_robust_says_when_the_nominal_robot_itself_fails(tmp_path):
    ok, data = _sweep_text(tmp_path, "max_sensitivity_db = 6.0\nmax_tilt_deg = 15.0")
    assert "nominal robot" not in ok and data["nominal_failing"] == []
    # the example's tilt loop has a peak |T| of 5.43 dB: a 5 dB limit fails the nominal robot itself
    bad, data = _sweep_text(tmp_path, "max_sensitivity_db = 5.0\nmax_tilt_deg = 15.0")
    assert data["nominal_failing"] == ["tilt_loop: max_sensitivity_db (|T|)"]
    assert "  the nominal robot itself fails: tilt_loop: max_sensitivity_db (|T|) (judged as every sample is)" in bad


@pytest.mark.slow
def test_worst_samples_leave_out_the_same_for_all_and_mark_what_breaks_a_limit(tmp_path):
    text, data = _sweep_text(tmp_path, "max_sensitivity_db = 6.0\nmax_tilt_deg = 11.5\nmin_phase_margin_deg = 35.0")
    worst, same = text[text.index("worst samples") :].split("  the same in every sample: ")
    assert "scenario:circle: saturated_time = 0 s" in same  # no saturation at all: no worst sample
    for w in data["worst"]:
        label = f"{w['scope']}: {w['metric']} = "
        assert (label in same) == (w["value"] == w["best"]) and (label in worst) == (w["value"] != w["best"])
        limit = {"max_tilt_deg": 11.5, "peak_complementary_db": 6.0, "peak_sensitivity_db": 6.0}.get(w["metric"])
        if limit is not None:  # marked exactly when the worst value is beyond the limit
            assert (w["breaks"] is not None) == (w["value"] > limit), w
        elif w["metric"] == "phase_margin_deg":
            assert (w["breaks"] is not None) == (w["value"] < 35.0), w
        else:
            assert w["breaks"] is None, w
    marked = [line for line in worst.splitlines()[1:] if "FAILS" in line]
    assert marked and all(re.search(r"FAILS \S+( \(\S+\))?, limit (<=|>=|\|x\| >=) ", line) for line in marked)
    assert "scenario:circle: max_tilt_deg = " in worst and " deg (sample " in worst  # with its unit
