"""The analysed loops, plant and controller as linear systems with named, unit-carrying signals.

Each becomes a :class:`LinearSystem` ``x' = A x + B u, y = C x + D u`` (``x[k+1] = ...``
for a sampled one, sample time ``dt``; 0 for a continuous one). A *loop* has the plant
input it is broken at as its input and the controller's feedback signal as its output:
it is closed by ``u = -y`` (negative unity feedback, ``feedback_sign = -1``), so
``L = C (sI - A)^-1 B`` is the loop transfer function the margins describe and
``A - B C`` the closed loop. The other systems are not closed by anything
(``feedback_sign = 0``). :func:`as_statespace` turns one into a ``control.StateSpace``
with the same names (python-control is imported only there).

Systems (keys of :func:`loop_systems`):

``tilt``               eq. (31) broken at u2 (N m), the outer loop open (v_d constant).
``yaw_inner``          the inner yaw loop alone, ``theta'' = w`` broken at w (rad/s^2):
                       eq. (29) after the linearising eq. (27); ``L = k / s``.
``loop_u1``            the whole linearised cascade broken at u1 (N m), everything else
``loop_u2``            closed (outer loop, the other inner loop): at u1 the yaw loop as
                       the robot has it.
``tilt_sampled``       the same loops as the firmware runs them (ZOH at the sample time,
``yaw_inner_sampled``  the delay, the velocity filter, the measurement path:
``loop_u1_sampled``    :mod:`.firmware_loop`), when a sample time is set.
``loop_u2_sampled``
``cascade``            the cascade with both plant inputs (u1, u2, N m) broken:
                       ``A = J + B K``, ``C = K``; closing ``u = -y`` gives J.
``cascade_sampled``    the same as the firmware runs it, one discrete system (plant,
                       measurement, filter and delay states; ``u = -y`` closes it).
``cascade_closed``     the closed cascade J with torques added at the plant inputs as
                       inputs and all seven error coordinates as outputs.
``tilt_closed``        the closed tilt/velocity loop from the reference v_d (m/s) to
                       alpha, alpha', v and u2.
``yaw_closed``         the closed inner yaw loop from the references theta'_d, theta''_d
                       to theta' and w.
``plant``              the robot linearised about tracking the line, in error
                       coordinates: inputs u1, u2, outputs the seven errors.
``controller``         the whole controller linearised there: inputs the seven errors,
                       outputs u1, u2 (``D = -K``); ``plant`` and ``controller`` in a
                       loop give ``cascade_closed``.

Every system names where its delay is (``delay``: a sampled system's plant-input delay,
already in its states) and flags its marginal modes (``marginal_modes``: eigenvalues of
its closed form, ``A - B C`` for a loop, ``A`` otherwise, on the stability boundary to
within 1e-9 of its frequency scale; e.g. the along-track mode of the paper's law,
exactly zero).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .firmware_loop import CASCADE_SIGNALS, firmware_cascade_matrices
from .kernel import STAB_TOL, Loop, _ro
from .run import Analysis

__all__ = ["SYSTEMS_FORMAT", "LinearSystem", "as_statespace", "loop_systems", "statespaces"]

SYSTEMS_FORMAT = "balbot-systems/2"
"""Format tag of the exported systems (``balbot analyze --export``)."""

_TILT_STATES = (("alpha", "rad"), ("alpha_dot", "rad/s"), ("v", "m/s"))
_YAW_STATES = (("theta_dot", "rad/s"),)
LOOP_FEEDBACK = "u = -y"
"""How a loop is closed (negative unity feedback)."""


@dataclass(frozen=True, kw_only=True)
class LinearSystem:
    """``x' = A x + B u, y = C x + D u`` (or its sampled form) with named signals.

    Attributes
    ----------
    name : str
        Key of the system (``tilt``, ``yaw_inner``, ``cascade_sampled``, ...).
    description : str
        What it is and where the loop is broken, in words.
    A, B, C, D : numpy.ndarray
        The matrices (read-only), shapes (n, n), (n, m), (p, n), (p, m).
    dt : float or None
        Sample time, s; ``None`` for a continuous system (exported as 0).
    states, inputs, outputs : tuple of str
        Signal names.
    state_units, input_units, output_units : tuple of str
        Their SI units.
    feedback : str
        How the system is closed: ``"u = -y"`` (a loop) or ``"none"``.
    kind : str
        ``loop``, ``closed``, ``plant`` or ``controller``.
    delay : float
        The plant-input delay modelled in the states, s (0 for a continuous system).
    """

    name: str
    description: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float | None
    states: tuple[str, ...]
    state_units: tuple[str, ...]
    inputs: tuple[str, ...]
    input_units: tuple[str, ...]
    outputs: tuple[str, ...]
    output_units: tuple[str, ...]
    feedback: str = LOOP_FEEDBACK
    kind: str = "loop"
    delay: float = 0.0

    def __post_init__(self) -> None:
        n, m, p = len(self.states), len(self.inputs), len(self.outputs)
        shapes = {"A": (n, n), "B": (n, m), "C": (p, n), "D": (p, m)}
        for key, shape in shapes.items():
            arr = np.asarray(getattr(self, key), dtype=float).reshape(shape)
            object.__setattr__(self, key, _ro(arr))
        if (len(self.state_units), len(self.input_units), len(self.output_units)) != (n, m, p):
            raise ValueError(f"{self.name}: one unit per signal expected")

    @property
    def feedback_sign(self) -> int:
        """-1 for a loop closed by ``u = -y``, 0 for a system closed by nothing."""
        return -1 if self.feedback == LOOP_FEEDBACK else 0

    @property
    def ts(self) -> float:
        """The sample time as MATLAB and python-control take it: 0 for a continuous system, s."""
        return 0.0 if self.dt is None else float(self.dt)

    def closed_form(self) -> np.ndarray:
        """``A - B C`` for a loop (``u = -y``), ``A`` otherwise."""
        A, B, C = np.asarray(self.A), np.asarray(self.B), np.asarray(self.C)
        out: np.ndarray = A - B @ C if self.feedback_sign else A.copy()
        return out

    @property
    def marginal_modes(self) -> np.ndarray:
        """Eigenvalues of :meth:`closed_form` on the stability boundary (s, or z when sampled).

        A mode is marginal when its growth rate (``Re s``, or ``(|z| - 1) / dt``) is within
        1e-9 of the system's frequency scale (the geometric mean of its nonzero eigenvalue
        magnitudes, as s-equivalents), relative to the mode's own magnitude when faster.
        """
        ev = np.linalg.eigvals(self.closed_form()).astype(complex) if len(self.states) else np.zeros(0, complex)
        if self.dt is None:
            s, rate = ev, ev.real
        else:
            nz = np.abs(ev) > 1e-300
            s = np.full(ev.shape, -np.inf + 0j)
            s[nz] = np.log(ev[nz]) / self.dt
            rate = np.where(nz, (np.abs(ev) - 1.0) / self.dt, -np.inf)
        mags = np.abs(s[np.isfinite(s)])
        mags = mags[mags > 1e-12 * max(float(mags.max(initial=0.0)), 1e-300)]
        scale = float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0
        with np.errstate(invalid="ignore"):
            mask = np.isfinite(s) & (np.abs(rate) <= STAB_TOL * scale * np.maximum(1.0, np.abs(s) / scale))
        return _ro(ev[mask], complex)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready values (matrices as nested lists, ``dt`` 0 when continuous)."""
        return {
            "description": self.description,
            "kind": self.kind,
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "C": self.C.tolist(),
            "D": self.D.tolist(),
            "dt": self.ts,
            "states": list(self.states),
            "state_units": list(self.state_units),
            "inputs": list(self.inputs),
            "input_units": list(self.input_units),
            "outputs": list(self.outputs),
            "output_units": list(self.output_units),
            "feedback": self.feedback,
            "feedback_sign": self.feedback_sign,
            "delay_s": self.delay,
            "marginal_modes": [[float(z.real), float(z.imag)] for z in self.marginal_modes],
        }


def _from_loop(name: str, loop: Loop, states: tuple[tuple[str, str], ...], u: tuple[str, str]) -> LinearSystem:
    """A SISO loop as a system: input the broken plant input, output the fed-back signal."""
    names = list(loop.state_names) or list(states)
    extra = loop.order - len(names)
    names += [(f"{u[0]}[k-{i}]", u[1]) for i in range(1, extra + 1)]
    return LinearSystem(
        name=name,
        description=f"{loop.description}; closed by {u[0]} = -y",
        A=loop.A,
        B=loop.B,
        C=loop.C,
        D=np.zeros((1, 1)),
        dt=loop.dt,
        states=tuple(s for s, _ in names),
        state_units=tuple(s for _, s in names),
        inputs=(u[0],),
        input_units=(u[1],),
        outputs=(f"y_{u[0]}",),
        output_units=(u[1],),
        delay=loop.delay if loop.discrete else 0.0,
    )


def loop_systems(analysis: Analysis) -> dict[str, LinearSystem]:
    """Every analysed loop, closed loop, the plant and the controller as :class:`LinearSystem`.

    Parameters
    ----------
    analysis : Analysis
        The result of :func:`~balbot_cli.analysis.analyze`.

    Returns
    -------
    dict of str to LinearSystem
        See the module notes: ``tilt``, ``yaw_inner``, ``tilt_closed``, ``yaw_closed``;
        with a sample time the ``*_sampled`` loops; with the cascade ``loop_u1``,
        ``loop_u2``, ``cascade``, ``cascade_closed``, ``plant``, ``controller`` (and
        ``cascade_sampled`` with a sample time).
    """
    u1, u2, w = ("u1", "N m"), ("u2", "N m"), ("w", "rad/s^2")
    out = {
        "tilt": _from_loop("tilt", analysis.tilt.loop, _TILT_STATES, u2),
        "yaw_inner": _from_loop("yaw_inner", analysis.yaw.loop, _YAW_STATES, w),
    }
    out.update(_closed_inner(analysis))
    if analysis.tilt_sampled is not None and analysis.yaw_sampled is not None:
        out["tilt_sampled"] = _from_loop("tilt_sampled", analysis.tilt_sampled.loop, _TILT_STATES, u2)
        out["yaw_inner_sampled"] = _from_loop("yaw_inner_sampled", analysis.yaw_sampled.loop, _YAW_STATES, w)
    c = analysis.cascade
    if not (c.available and c.input_matrix.size):
        return out
    keep = range(7) if c.along_track_gain != 0.0 else range(1, 7)
    kept = tuple(CASCADE_SIGNALS[i] for i in keep)
    for lp, u in zip(c.broken_loops, (u1, u2), strict=True):
        key = f"loop_{u[0]}"
        out[key] = _from_loop(key, lp, kept, u)
    for lp, u in zip(analysis.cascade_sampled_loops, (u1, u2)[: len(analysis.cascade_sampled_loops)], strict=True):
        key = f"loop_{u[0]}_sampled"
        out[key] = _from_loop(key, lp, kept, u)
    out.update(_cascade_systems(analysis))
    return out


def _closed_inner(a: Analysis) -> dict[str, LinearSystem]:
    """The closed inner loops from their references (``tilt_closed``, ``yaw_closed``)."""
    tl = a.tilt.loop
    A, B, K = np.asarray(tl.A), np.asarray(tl.B), np.asarray(tl.C)
    k20 = float(a.gains.k20)
    names, units = tuple(s for s, _ in _TILT_STATES), tuple(s for _, s in _TILT_STATES)
    tilt = LinearSystem(
        name="tilt_closed",
        description=(
            "closed tilt/velocity loop, eq. (31) under eq. (32) (u2 = -K x + k20 v_d), from the reference v_d "
            "to the states and u2; the outer loop open"
        ),
        A=A - B @ K,
        B=k20 * B,
        C=np.vstack([np.eye(3), -K]),
        D=np.array([[0.0], [0.0], [0.0], [k20]]),
        dt=None,
        states=names,
        state_units=units,
        inputs=("v_d",),
        input_units=("m/s",),
        outputs=(*names, "u2"),
        output_units=(*units, "N m"),
        feedback="none",
        kind="closed",
    )
    k = float(a.yaw_k)
    ff = 1.0 if a.law is None or a.law.yaw.feedforward else 0.0
    yaw = LinearSystem(
        name="yaw_closed",
        description=(
            "closed inner yaw loop theta'' = w, w = [theta''_d] - k (theta' - theta'_d) (eq. 29), from the "
            "references theta'_d and theta''_d (fed forward only with [controller.yaw] feedforward) to theta' and w"
        ),
        A=np.array([[-k]]),
        B=np.array([[k, ff]]),
        C=np.array([[1.0], [-k]]),
        D=np.array([[0.0, 0.0], [k, ff]]),
        dt=None,
        states=("theta_dot",),
        state_units=("rad/s",),
        inputs=("theta_dot_d", "theta_ddot_d"),
        input_units=("rad/s", "rad/s^2"),
        outputs=("theta_dot", "w"),
        output_units=("rad/s", "rad/s^2"),
        feedback="none",
        kind="closed",
    )
    return {"tilt_closed": tilt, "yaw_closed": yaw}


def _full_state(
    name: str, description: str, A: np.ndarray, B: np.ndarray, inputs: tuple[str, str], kind: str
) -> LinearSystem:
    """A continuous system in the cascade's error coordinates whose outputs are its states
    (C = I, D = 0), driven by two torques in N m."""
    names = tuple(s for s, _ in CASCADE_SIGNALS)
    units = tuple(s for _, s in CASCADE_SIGNALS)
    return LinearSystem(
        name=name,
        description=description,
        A=A,
        B=B,
        C=np.eye(len(names)),
        D=np.zeros((len(names), 2)),
        dt=None,
        states=names,
        state_units=units,
        inputs=inputs,
        input_units=("N m", "N m"),
        outputs=names,
        output_units=units,
        feedback="none",
        kind=kind,
    )


def _cascade_systems(a: Analysis) -> dict[str, LinearSystem]:
    """``cascade``, ``cascade_sampled``, ``cascade_closed``, ``plant`` and ``controller``."""
    c = a.cascade
    J, Bu, K = np.asarray(c.jacobian), np.asarray(c.input_matrix), np.asarray(c.feedback)
    names = tuple(s for s, _ in CASCADE_SIGNALS)
    units = tuple(s for _, s in CASCADE_SIGNALS)
    line = f"linearised about tracking a line at {c.speed:g} m/s"
    out = {
        "cascade": LinearSystem(
            name="cascade",
            description=(
                f"whole cascade {line}, both plant inputs u1 = tau1 - tau2, u2 = tau1 + tau2 broken "
                "(A = J + B K, C = K); closed by u = -y"
            ),
            A=J + Bu @ K,
            B=Bu,
            C=K,
            D=np.zeros((2, 2)),
            dt=None,
            states=names,
            state_units=units,
            inputs=("u1", "u2"),
            input_units=("N m", "N m"),
            outputs=("y_u1", "y_u2"),
            output_units=("N m", "N m"),
        ),
        "cascade_closed": _full_state(
            "cascade_closed",
            f"whole cascade {line}, closed (A = J, exact Jacobian); inputs: torques added at the plant "
            "inputs u1, u2; outputs: the error coordinates",
            J,
            Bu,
            ("du1", "du2"),
            "closed",
        ),
        "plant": _full_state(
            "plant",
            f"the robot (eq. 12 with the kinematics) {line}, in error coordinates: the plant alone",
            J + Bu @ K,
            Bu,
            ("u1", "u2"),
            "plant",
        ),
        "controller": LinearSystem(
            name="controller",
            description=(
                f"the whole controller (outer law eqs. 23-25, inner laws eqs. 27-29, 32) {line}: "
                "(u1, u2) = -K e; u = controller(plant outputs) closes the cascade"
            ),
            A=np.zeros((0, 0)),
            B=np.zeros((0, len(names))),
            C=np.zeros((2, 0)),
            D=-K,
            dt=None,
            states=(),
            state_units=(),
            inputs=names,
            input_units=units,
            outputs=("u1", "u2"),
            output_units=("N m", "N m"),
            feedback="none",
            kind="controller",
        ),
    }
    if a.firmware is not None and a.law is not None:
        m = firmware_cascade_matrices(a.law, c.speed, a.firmware)
        st = m["states"]
        out["cascade_sampled"] = LinearSystem(
            name="cascade_sampled",
            description=(
                f"whole cascade as the firmware runs it ({a.firmware.text}) {line}, both plant inputs broken "
                "before the delay; states: plant, measurement, filter, delay; closed by u = -y"
            ),
            A=m["Ad"],
            B=m["Bd"],
            C=m["Cd"],
            D=np.zeros((2, 2)),
            dt=a.firmware.sample_time,
            states=tuple(s for s, _ in st),
            state_units=tuple(s for _, s in st),
            inputs=("u1", "u2"),
            input_units=("N m", "N m"),
            outputs=("y_u1", "y_u2"),
            output_units=("N m", "N m"),
            delay=a.firmware.delay,
        )
    return out


def as_statespace(system: LinearSystem) -> Any:
    """The system as a ``control.StateSpace`` with named states, inputs and outputs.

    ``dt`` is python-control's: 0 for a continuous system, the sample time (s) for a
    sampled one. Units are not part of python-control's model; they stay in
    :class:`LinearSystem`.
    """
    import control

    return control.ss(
        np.array(system.A),
        np.array(system.B),
        np.array(system.C),
        np.array(system.D),
        system.ts,
        states=list(system.states),
        inputs=list(system.inputs),
        outputs=list(system.outputs),
        name=system.name,
    )


def statespaces(analysis: Analysis) -> dict[str, Any]:
    """:func:`loop_systems` as ``control.StateSpace`` objects (see :func:`as_statespace`)."""
    return {name: as_statespace(s) for name, s in loop_systems(analysis).items()}
