"""The whole linear analysis of a design: both loops, sampled loops, root loci, cascade."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from ..controller import ControlLaw, InnerGains
from .cascade import CascadeAnalysis, cascade_analysis
from .firmware_loop import FirmwareModel, firmware_cascade_loops, firmware_tilt_loop, firmware_yaw_loop
from .kernel import Loop
from .loops import tilt_gain_loop, tilt_loop, yaw_loop
from .margins import LoopAnalysis, analyze_loop
from .rootlocus import RootLocus, root_locus

__all__ = ["Analysis", "analyze"]


@dataclass(frozen=True, kw_only=True)
class Analysis:
    """The linear analysis of a config.

    Attributes
    ----------
    v0 : float
        Operating speed, m/s (eq. 31 does not depend on it).
    gains : InnerGains
        Inner-loop gains used.
    yaw_k : float
        Yaw gain, 1/s.
    tilt, yaw : LoopAnalysis
        The continuous loops.
    tilt_sampled, yaw_sampled : LoopAnalysis or None
        The sampled loops as the firmware runs them (:mod:`.firmware_loop`: ZOH, the
        delay, the velocity filter and the measurement path of :attr:`firmware`).
    loci : tuple of RootLocus
        Tilt loop against kappa, k10, k11, k20; yaw loop against k.
    cascade : CascadeAnalysis
        The linearised cascade.
    sample_time : float or None
        s.
    delay : float
        s.
    notes : tuple of str
        Statements about the method that a reader should see.
    firmware : FirmwareModel or None
        The sampled controller analysed (``None``: no sample time).
    cascade_sampled_loops : tuple of Loop
        The whole cascade as the firmware runs it, broken at u1 and at u2 (when both a
        sample time and the cascade are analysed); their margins in
        :attr:`cascade_sampled`, computed on first read.
    law : ControlLaw or None
        The law analysed (for the systems of :func:`~.systems.loop_systems`).
    """

    v0: float
    gains: InnerGains
    yaw_k: float
    tilt: LoopAnalysis
    yaw: LoopAnalysis
    tilt_sampled: LoopAnalysis | None
    yaw_sampled: LoopAnalysis | None
    loci: tuple[RootLocus, ...]
    cascade: CascadeAnalysis
    sample_time: float | None
    delay: float
    notes: tuple[str, ...]
    firmware: FirmwareModel | None = None
    cascade_sampled_loops: tuple[Loop, ...] = ()
    law: ControlLaw | None = None

    @cached_property
    def cascade_sampled(self) -> tuple[LoopAnalysis, ...]:
        """Margins and poles of :attr:`cascade_sampled_loops`, on first read."""
        return tuple(analyze_loop(lp) for lp in self.cascade_sampled_loops)


def analyze(
    law: ControlLaw,
    *,
    v0: float = 0.0,
    sample_time: float | None = None,
    delay: float = 0.0,
    cascade_speed: float | None = None,
    cascade_heading: float = 0.0,
    cascade_source: str = "given",
    loci: bool = True,
    firmware: FirmwareModel | None = None,
) -> Analysis:
    """Run the whole linear analysis of a design.

    Parameters
    ----------
    law : ControlLaw
        Robot and controller (inner gains, yaw gain, outer gains).
    v0 : float, default 0
        Operating speed reported for the linearisation, m/s (eq. 31 does not depend on it).
    sample_time : float or None
        Controller sample time, s; ``None``: no sampled analysis.
    delay : float, default 0
        Plant-input delay of the sampled loops, s (needs a sample time).
    cascade_speed : float or None
        Speed of the straight line about which the whole cascade is linearised, m/s;
        ``None``: no cascade analysis.
    cascade_heading : float, default 0
        Direction of that line, rad.
    cascade_source : str
        Where the cascade speed comes from (for its summary line).
    loci : bool, default True
        Compute the root loci (gains, boundary crossings, stable intervals; their
        branches, the only part that needs python-control, only when first read, see
        :class:`RootLocus`); the gate does not show them.
    firmware : FirmwareModel or None
        The sampled controller with its filter and measurement path (its sample time and
        delay are those of the sampled analysis; ``sample_time`` and ``delay`` must then
        be left out or agree). ``None`` with a sample time: a controller without filter
        on ideal sensors.
    """
    if firmware is not None:
        if (sample_time is not None and sample_time != firmware.sample_time) or (delay and delay != firmware.delay):
            raise ValueError("sample_time and delay are the firmware's: give them once")
        sample_time, delay = firmware.sample_time, firmware.delay
    if delay and sample_time is None:
        raise ValueError("a delay needs a sample time: it is modelled in the sampled loop")
    if firmware is None and sample_time is not None:
        firmware = FirmwareModel(sample_time=sample_time, delay=delay)
    params = law.robot
    gains = law.gains
    k = float(law.yaw.k)
    tl, yl = tilt_loop(params, gains), yaw_loop(k)
    tilt, yaw = analyze_loop(tl), analyze_loop(yl)
    ts = ys = None
    if firmware is not None:
        ts = analyze_loop(firmware_tilt_loop(params, gains, firmware))
        ys = analyze_loop(firmware_yaw_loop(k, firmware))
    rl: tuple[RootLocus, ...] = ()
    if loci:
        rl = (
            root_locus(tl, 1.0),
            root_locus(tilt_gain_loop(params, gains, "k10"), gains.k10),
            root_locus(tilt_gain_loop(params, gains, "k11"), gains.k11),
            root_locus(tilt_gain_loop(params, gains, "k20"), gains.k20),
            root_locus(yl, k),
        )
    v0 = float(v0)
    notes = [
        f"operating point v0 = {v0:g} m/s; the matrices of eq. (31) do not depend on v0 for this model",
        "tilt loop broken at u2 = tau1 + tau2, yaw loop at u1 = tau1 - tau2 (L = k/s after eq. 27)",
        "gain margins: stability boundaries of the scaled closed loop A - kappa B C (checked by eigenvalues)",
    ]
    if firmware is not None:
        notes.append(
            f"sampled: ZOH at Ts = {sample_time:g} s, delay {delay:g} s as exact extra discrete states "
            "(modified z-transform for a fraction of Ts; no Pade); " + firmware.text
        )
    if cascade_speed is None:
        casc = CascadeAnalysis(available=False, reason="not requested")
    else:
        casc = cascade_analysis(law, cascade_speed, cascade_heading, source=cascade_source)
    fw_cascade: tuple[Loop, ...] = ()
    if firmware is not None and casc.available and cascade_speed is not None:
        fw_cascade = firmware_cascade_loops(law, cascade_speed, firmware)
    return Analysis(
        v0=v0,
        gains=gains,
        yaw_k=k,
        tilt=tilt,
        yaw=yaw,
        tilt_sampled=ts,
        yaw_sampled=ys,
        loci=rl,
        cascade=casc,
        sample_time=sample_time,
        delay=float(delay),
        notes=tuple(notes),
        firmware=firmware,
        cascade_sampled_loops=fw_cascade,
        law=law,
    )
