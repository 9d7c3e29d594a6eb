"""``[firmware] target``: does the controller's measured step fit the robot's microcontroller?

With ``target`` set to a benchmarked microcontroller (:data:`balbot_cli.config.targets.MCU_TARGETS`),
``balbot check`` holds the sample period to the worst controller step measured there (the
export with every controller feature on, so an upper bound for any config): the step must
fit in ``sample_time`` (a check that fails the gate), and a ``delay`` shorter than the step
itself cannot be the robot's (a warning: the torque cannot reach the motors before the
step that computes it has run; ``docs/firmware.md`` shows how to measure the delay).
"""

from __future__ import annotations

from ..config import Config
from ..config.targets import MCU_TARGETS, describe_step
from .check import Check

__all__ = ["firmware_target_checks", "firmware_target_warnings"]


def firmware_target_checks(cfg: Config) -> tuple[Check, ...]:
    """The check ``firmware: target_step_time <= sample_time`` (none without a target)."""
    fw = cfg.firmware
    if fw is None or fw.target is None:
        return ()
    t = MCU_TARGETS[fw.target]
    step = t.step_time()
    return (
        Check(
            name="target_step_time",
            scope="firmware",
            value=step,
            limit=fw.sample_time,
            unit="s",
            relation="<=",
            passed=step <= fw.sample_time,
            detail=f"the worst controller step measured on {t.name} ({t.precision} export, {describe_step(t)}) "
            "must fit in the sample period",
        ),
    )


def firmware_target_warnings(cfg: Config) -> list[str]:
    """A warning when ``[firmware] delay`` is below the target's controller step."""
    fw = cfg.firmware
    if fw is None or fw.target is None:
        return []
    t = MCU_TARGETS[fw.target]
    step = t.step_time()
    if fw.delay >= step:
        return []
    return [
        f"{cfg.source}: firmware.delay = {fw.delay:g} s is below the controller's own step on {t.name} "
        f"({describe_step(t)}): the torque cannot reach the motors before the step has run; measure the "
        "delay from the sensor read to the motor command on the robot (docs/firmware.md) and set it"
    ]
