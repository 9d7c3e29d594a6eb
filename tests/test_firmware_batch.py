"""The compiled firmware-faithful batch against the single firmware run (``simulate_firmware``).

Both run the same sampled controller, sensors (the same seeded draws), delay and motor
limit; between the firmware's instants the single run integrates the plant with DOP853,
the batch with Dormand-Prince 5(4), both at rtol = 1e-8, atol = 1e-10. Every metric must
agree to 1e-6 and the discrete ones (fell, number of switches) exactly, as for the
continuous batch engine.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from test_batch import assert_metrics_close

from balbot_cli.config import load_config
from balbot_cli.design import inner_loop_gains
from balbot_cli.model import initial_state
from balbot_cli.pipeline import law_from_config
from balbot_cli.simulation import FirmwareSettings, MotorModel, SensorModel, SimulationSettings, simulate_firmware
from balbot_cli.simulation.batch import ReferenceSpec
from balbot_cli.simulation.firmware_batch import simulate_firmware_batch
from balbot_cli.simulation.sensors import Sensors, noise_draws

CFG = load_config(None)
CFG_FIRMWARE = Path(__file__).resolve().parents[1] / "examples" / "firmware.toml"
BASE = law_from_config(CFG)
SETTINGS = CFG.simulation


def batch_and_singles(laws, spec, x0s, duration, firmware, sensors, motor, settings=SETTINGS):
    batch = simulate_firmware_batch(
        laws=laws, reference=spec, x0=np.array(x0s), duration=duration, settings=settings, firmware=firmware,
        sensors=sensors, motor=motor,
    )  # fmt: skip
    common = dict(duration=duration, settings=settings, firmware=firmware, sensors=sensors, motor=motor)
    singles = [
        simulate_firmware(law=law, reference=spec.reference(), x0=x0, **common)  # type: ignore[arg-type]
        for law, x0 in zip(laws, x0s, strict=True)
    ]
    return batch, singles


def test_noise_draws_are_the_sensors_draws():
    """The batch takes all draws at once; Sensors takes three per sample from the same generator."""
    model = SensorModel(tilt_noise=0.01, gyro_noise=0.02, seed=7)
    sens = Sensors(model, 0.1, 0.4, 0.01, np.zeros(8))
    one_by_one = np.array([sens._rng.standard_normal(3) for _ in range(50)])
    np.testing.assert_array_equal(noise_draws(model, 50), one_by_one)


CASES = [
    # (sample time, delay as a fraction of it, velocity cut-off, sensors, motor)
    (0.01, 0.0, None, None, False),
    (0.01, 0.2, 20.0, "encoders", True),
    (0.005, 1.5, 15.0, "gyro", False),
    (0.02, 0.5, None, "encoders", True),
    (0.01, 1.0, 30.0, "gyro", True),
]


@pytest.mark.slow
@pytest.mark.parametrize(("ts", "delay", "cutoff", "sensing", "with_motor"), CASES)
def test_firmware_batch_equals_the_single_firmware_run(random_robot, ts, delay, cutoff, sensing, with_motor):
    """Random robots (their own inner poles, sampled fast enough to be stable: |p| Ts <= 0.25),
    the circle and the line, every combination of delay (none, within a sample, beyond one),
    velocity filter, sensors (noise, encoder counts, yaw rate from the encoders or the gyro)
    and motor limit."""
    rng = np.random.default_rng(int(1e4 * ts + 100 * delay + (cutoff or 0)))
    sensors = None
    if sensing is not None:
        sensors = SensorModel(
            tilt_noise=math.radians(0.1), gyro_noise=math.radians(0.2), gyro_bias=math.radians(0.05),
            encoder_cpr=int(rng.integers(512, 4096)), yaw_rate=sensing, seed=int(rng.integers(100)),
        )  # fmt: skip
    firmware = FirmwareSettings(sample_time=ts, delay=delay * ts, velocity_cutoff_hz=cutoff)
    laws, x0s = [], []
    for _ in range(3):
        robot = random_robot(rng)
        w = math.sqrt(robot.g / robot.l)
        top = min(0.25 / ts, 2.5 * w)
        gains = inner_loop_gains(robot, sorted(-rng.uniform(0.4, 1.0, 3) * top))
        laws.append(dataclasses.replace(BASE, robot=robot, gains=gains))
        x0s.append(
            initial_state(robot, x=rng.uniform(-0.3, 0.3), y=rng.uniform(-0.3, 0.3), alpha=rng.uniform(-0.1, 0.1))
        )
    motor = None
    if with_motor:  # a stall torque of 1-3 x m0 g l of the first robot (the others may saturate)
        r0 = laws[0].robot
        motor = MotorModel(
            kt=0.5, resistance=1.2, supply_voltage=1.2 / 0.5 * rng.uniform(1.0, 3.0) * r0.m0 * r0.g * r0.l
        )
    for spec in (
        ReferenceSpec(kind="circle", options=(("center", (0.0, 1.0)), ("radius", 1.0), ("speed", 0.8))),
        ReferenceSpec(kind="line", options=(("start", (0.0, 0.0)), ("heading", 0.7), ("speed", 0.6))),
    ):
        batch, singles = batch_and_singles(laws, spec, x0s, 4.0, firmware, sensors, motor)
        for i, single in enumerate(singles):
            assert batch.status[i] == 0
            assert_metrics_close(batch.metrics(i), single.metrics, f"{spec.kind}[{i}]")
            np.testing.assert_allclose(batch.final_state[i], single.states[-1], rtol=1e-6, atol=1e-6)


@pytest.mark.slow
def test_firmware_batch_falls_like_the_single_run():
    """Pushed over under a weak motor: the same fall; beyond the fall limit at t = 0: fallen at 0."""
    robot = dataclasses.replace(BASE.robot, tau_max=1.0)
    law = dataclasses.replace(BASE, robot=robot)
    settings = SimulationSettings(fall_deg=45.0)
    firmware = FirmwareSettings(sample_time=0.01, delay=0.004, velocity_cutoff_hz=20.0)
    spec = ReferenceSpec(kind="line", options=(("start", (0.0, 0.0)), ("heading", 0.0), ("speed", 0.0)))
    x0s = [initial_state(robot, alpha=a, alpha_dot=w) for a, w in ((0.05, 0.1), (0.3, 1.0), (0.9, 0.0))]
    motor = MotorModel(kt=0.5, resistance=1.2, supply_voltage=6.0)
    batch, singles = batch_and_singles([law] * 3, spec, x0s, 3.0, firmware, None, motor, settings)
    for i, single in enumerate(singles):
        assert_metrics_close(batch.metrics(i), single.metrics, f"hold[{i}]")
    assert [s.metrics.fell for s in singles] == [False, True, True]
    assert batch.metrics(2).fell_at == 0.0


@pytest.mark.slow
def test_firmware_batch_has_the_single_runs_budget_of_evaluations():
    """A run past its budget of evaluations (the Python loop's: a restart per sample and per
    command on top) stops with STATUS_STALLED where the single run raises; within it, as before."""
    from balbot_cli.errors import SimulationError
    from balbot_cli.simulation.batch import STATUS_OK, STATUS_STALLED
    from balbot_cli.simulation.settings import evaluation_budget

    firmware = FirmwareSettings(sample_time=0.01)
    spec = ReferenceSpec(kind="line", options=(("start", (0.0, 0.0)), ("heading", 0.0), ("speed", 0.5)))
    x0 = initial_state(BASE.robot, alpha=0.05)
    tight = SimulationSettings(max_evaluations=400)
    batch = simulate_firmware_batch(laws=[BASE], reference=spec, x0=x0[None, :], duration=2.0, settings=tight,
                                    firmware=firmware)  # fmt: skip
    assert list(batch.status) == [STATUS_STALLED] and batch.column("nfev")[0] > 400
    with pytest.raises(SimulationError, match="stalled"):
        simulate_firmware(law=BASE, reference=spec.reference(), x0=x0, duration=2.0, settings=tight, firmware=firmware)
    batch = simulate_firmware_batch(laws=[BASE], reference=spec, x0=x0[None, :], duration=2.0, settings=SETTINGS,
                                    firmware=firmware)  # fmt: skip
    assert list(batch.status) == [STATUS_OK]
    assert batch.column("nfev")[0] <= evaluation_budget(SETTINGS, 2.0, restarts=2 * 201)


@pytest.mark.slow
def test_the_example_firmware_config_in_the_batch():
    """examples/firmware.toml (20 s circle and line, noise, encoders, motor, delay, filter)."""
    from balbot_cli.pipeline import scenario_initial_state

    cfg = load_config(CFG_FIRMWARE)
    law = law_from_config(cfg)
    for sc in cfg.scenarios:
        x0 = scenario_initial_state(cfg, sc)
        spec = ReferenceSpec(kind=sc.reference, options=sc.options)
        batch, (single,) = batch_and_singles(
            [law], spec, [x0], sc.duration, cfg.firmware, cfg.sensors, cfg.motor, cfg.simulation
        )
        assert_metrics_close(batch.metrics(0), single.metrics, sc.name)
        assert single.metrics.switches >= 1


def test_compile_notice_only_when_a_kernel_must_be_compiled(monkeypatch):
    """The progress line before a first compilation: none when the kernel is cached or loaded."""
    from balbot_cli.simulation import firmware_batch

    monkeypatch.setattr(firmware_batch, "kernel_cached", lambda: False)
    monkeypatch.setattr(firmware_batch, "firmware_kernel_cached", lambda: True)
    assert "compiling the simulation kernel" in (firmware_batch.compile_notice() or "")
    assert firmware_batch.compile_notice(firmware=True) is None
    monkeypatch.setattr(firmware_batch, "kernel_cached", lambda: True)
    monkeypatch.setattr(firmware_batch, "firmware_kernel_cached", lambda: False)
    assert firmware_batch.compile_notice() is None
    assert "firmware simulation kernel" in (firmware_batch.compile_notice(firmware=True) or "")


def test_the_robust_notice_is_for_a_sweep_in_this_process(monkeypatch):
    """present.robust_text.compile_notice_text: the firmware kernel's notice with [firmware],
    the continuous one's without, and none for Dask workers or an empty sweep."""
    from balbot_cli.present.robust_text import compile_notice_text
    from balbot_cli.simulation import firmware_batch

    asked: list[bool] = []
    monkeypatch.setattr(firmware_batch, "compile_notice", lambda firmware=False: asked.append(firmware) or "line")
    fw, plain = load_config(CFG_FIRMWARE), load_config(None)
    assert compile_notice_text(fw, samples=5, in_process=True) == "line"
    assert compile_notice_text(plain, samples=5, in_process=True) == "line"
    assert asked == [True, False]
    assert compile_notice_text(fw, samples=5, in_process=False) is None
    assert compile_notice_text(plain, samples=0, in_process=True) is None
    assert asked == [True, False]


@pytest.mark.slow
def test_balbot_robust_prints_the_notice_on_a_terminal_only(monkeypatch, tmp_path):
    """The command prints the notice on stderr before the sweep, on a terminal only."""
    from typer.testing import CliRunner

    from balbot_cli.cli.app import app
    from balbot_cli.cli.commands import robust as robust_cmd
    from balbot_cli.simulation import firmware_batch

    monkeypatch.setattr(firmware_batch, "kernel_cached", lambda: False)
    args = ["robust", "-c", str(CFG_FIRMWARE.parent / "robust.toml"), "--samples", "2", "--no-region", "--json"]
    quiet = CliRunner().invoke(app, args)
    assert "compiling the simulation kernel" not in quiet.stderr
    monkeypatch.setattr(robust_cmd, "is_tty", lambda: True)
    loud = CliRunner().invoke(app, args)
    assert loud.stderr.startswith(firmware_batch.COMPILE_NOTICE.format(what="simulation kernel"))
    assert loud.stdout == quiet.stdout and loud.exit_code == quiet.exit_code


def test_the_firmware_cache_probe_sees_an_empty_cache(tmp_path, monkeypatch):
    from balbot_cli.simulation import firmware_batch

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(firmware_batch._firmware_kernel, "cache_info", lambda: type("I", (), {"currsize": 0})())
    assert firmware_batch.firmware_kernel_cached() is False


@pytest.mark.slow
def test_firmware_batch_with_dropouts_a_tilt_offset_and_an_excitation_equals_the_single_run():
    """Sensor dropouts (seeded NaN fields) through the fault policy, an IMU offset and the
    identification PRBS: the batch runs the same draws, policy and LFSR as the single run."""
    from balbot_cli.controller.sampled import Excitation
    from balbot_cli.pipeline import scenario_initial_state

    cfg = load_config(CFG_FIRMWARE)
    law = law_from_config(cfg)
    sensors = dataclasses.replace(cfg.sensors, dropout_rate=0.08, tilt_offset=math.radians(1.0))
    excitation = Excitation(amplitude=0.3, period=4, start=50, stop=600, lfsr0=Excitation.seed_state(3))
    firmware = dataclasses.replace(cfg.firmware, max_hold=1, excitation=excitation)  # some stale samples too
    sc = cfg.scenario("line")
    x0 = scenario_initial_state(cfg, sc)
    spec = ReferenceSpec(kind=sc.reference, options=sc.options)
    batch, (single,) = batch_and_singles([law], spec, [x0], 8.0, firmware, sensors, cfg.motor, cfg.simulation)
    assert_metrics_close(batch.metrics(0), single.metrics, "dropouts")
    np.testing.assert_allclose(batch.final_state[0], single.states[-1], rtol=1e-6, atol=1e-6)
    clean, _ = batch_and_singles([law], spec, [x0], 8.0, cfg.firmware, cfg.sensors, cfg.motor, cfg.simulation)
    assert clean.metrics(0).max_tilt_deg != batch.metrics(0).max_tilt_deg  # the dropouts did something
