"""The analysed systems as files: ``balbot analyze --export FILE`` (.json, .npz or .mat).

Every format holds, for each system of :func:`balbot_cli.analysis.loop_systems`, the
matrices A, B, C, D, the sample time (``dt`` / ``Ts``: 0 for a continuous system, as
MATLAB, Octave and python-control read it), the state, input and output names and their
units, a description, what it is (``kind``: loop, closed, plant, controller), how it is
closed (``feedback``: ``"u = -y"`` or ``"none"``; ``feedback_sign``: -1 or 0), the
plant-input delay its states already hold (``delay_s``, s; not an input delay to add)
and its marginal modes (eigenvalues of the closed form on the stability boundary, as
[re, im] pairs).

* ``.json``: ``{"format": "balbot-systems/2", "source": ..., "systems": {name: {...}}}``.
* ``.npz``: arrays ``<name>.A``, ``<name>.B``, ``<name>.C``, ``<name>.D``, ``<name>.dt``,
  ``<name>.feedback_sign``, ``<name>.delay_s``, ``<name>.marginal_modes`` (k x 2) and
  string arrays ``<name>.states``, ``<name>.state_units``, ..., ``<name>.feedback``,
  ``<name>.kind`` (no pickles: ``numpy.load(f)`` reads it with ``allow_pickle=False``);
  ``balbot_format`` and ``balbot_source``.
* ``.mat`` (MATLAB 5, :func:`scipy.io.savemat`): one struct per system with fields A, B,
  C, D, Ts, StateName, StateUnit, InputName, InputUnit, OutputName, OutputUnit (cell
  arrays), Description, Kind, Feedback, FeedbackSign, DelayInStates, MarginalModes, so
  that ``ss(s.A, s.B, s.C, s.D, s.Ts, 'StateName', s.StateName, ...)`` rebuilds it and
  ``feedback(ss(...), eye(size(s.D, 1)), s.FeedbackSign)`` closes a loop; the format and
  source as ``balbot_format`` and ``balbot_source`` (top-level names that shadow no
  MATLAB or Octave function: ``format`` and ``source`` do).

The bytes are deterministic: fixed zip timestamps in the .npz and a fixed header text in
the .mat (scipy writes the time of writing there).
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..analysis import SYSTEMS_FORMAT, LinearSystem

__all__ = ["EXPORT_FORMATS", "MAT_RESERVED", "export_bytes"]

EXPORT_FORMATS = (".json", ".npz", ".mat")
"""File suffixes ``balbot analyze --export`` writes."""

MAT_RESERVED = frozenset(
    {"format", "source", "ans", "pi", "eps", "inf", "nan", "i", "j", "e", "ss", "tf", "feedback", "margin", "step"}
)
"""Top-level .mat names that would shadow a MATLAB/Octave function or constant a user calls."""

_MAT_HEADER = b"MATLAB 5.0 MAT-file, written by balbot (balbot-systems/2)"


def _pairs(z: np.ndarray) -> list[list[float]]:
    return [[float(np.real(v)), float(np.imag(v))] for v in np.asarray(z, dtype=complex)]


def _json(systems: Mapping[str, LinearSystem], source: str) -> bytes:
    data = {
        "format": SYSTEMS_FORMAT,
        "source": source,
        "systems": {name: s.as_dict() for name, s in systems.items()},
    }
    return (json.dumps(data, indent=2, allow_nan=False) + "\n").encode("utf-8")


def _npz(systems: Mapping[str, LinearSystem], source: str) -> bytes:
    arrays: dict[str, np.ndarray] = {"balbot_format": np.array(SYSTEMS_FORMAT), "balbot_source": np.array(source)}
    for name, s in systems.items():
        for key in ("A", "B", "C", "D"):
            arrays[f"{name}.{key}"] = np.array(getattr(s, key))
        arrays[f"{name}.dt"] = np.array(s.ts)
        arrays[f"{name}.description"] = np.array(s.description)
        arrays[f"{name}.kind"] = np.array(s.kind)
        arrays[f"{name}.feedback"] = np.array(s.feedback)
        arrays[f"{name}.feedback_sign"] = np.array(s.feedback_sign)
        arrays[f"{name}.delay_s"] = np.array(s.delay)
        arrays[f"{name}.marginal_modes"] = np.array(_pairs(s.marginal_modes), dtype=float).reshape(-1, 2)
        for key in ("states", "state_units", "inputs", "input_units", "outputs", "output_units"):
            arrays[f"{name}.{key}"] = np.array(getattr(s, key), dtype=str)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for key, arr in arrays.items():
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            with zf.open(info, "w") as f:
                np.lib.format.write_array(f, arr, allow_pickle=False)
    return buf.getvalue()


def _cell(items: tuple[str, ...]) -> np.ndarray:
    cell = np.empty((len(items), 1), dtype=object)
    for i, item in enumerate(items):
        cell[i, 0] = item
    return cell


def _mat(systems: Mapping[str, LinearSystem], source: str) -> bytes:
    from scipy.io import savemat

    data: dict[str, Any] = {"balbot_format": SYSTEMS_FORMAT, "balbot_source": source}
    for name, s in systems.items():
        if name in MAT_RESERVED:
            raise ValueError(f"system name {name!r} would shadow a MATLAB function in a .mat file")
        data[name] = {
            "A": np.array(s.A),
            "B": np.array(s.B),
            "C": np.array(s.C),
            "D": np.array(s.D),
            "Ts": s.ts,
            "StateName": _cell(s.states),
            "StateUnit": _cell(s.state_units),
            "InputName": _cell(s.inputs),
            "InputUnit": _cell(s.input_units),
            "OutputName": _cell(s.outputs),
            "OutputUnit": _cell(s.output_units),
            "Description": s.description,
            "Kind": s.kind,
            "Feedback": s.feedback,
            "FeedbackSign": float(s.feedback_sign),
            "DelayInStates": float(s.delay),
            "MarginalModes": np.array(_pairs(s.marginal_modes), dtype=float).reshape(-1, 2),
        }
    buf = io.BytesIO()
    savemat(buf, data, format="5", oned_as="column")  # type: ignore[arg-type]  # a file object is fine
    raw = bytearray(buf.getvalue())
    raw[:116] = _MAT_HEADER.ljust(116, b" ")  # the header text holds scipy's time of writing
    return bytes(raw)


def export_bytes(systems: Mapping[str, LinearSystem], suffix: str, source: str) -> bytes:
    """The systems encoded for a file with ``suffix`` (one of :data:`EXPORT_FORMATS`).

    Parameters
    ----------
    systems : mapping of str to LinearSystem
        From :func:`balbot_cli.analysis.loop_systems`.
    suffix : str
        ``.json``, ``.npz`` or ``.mat``.
    source : str
        The config the systems come from (stored beside them).
    """
    writers = {".json": _json, ".npz": _npz, ".mat": _mat}
    if suffix not in writers:
        raise ValueError(f"unknown export format {suffix!r} (expected one of {', '.join(EXPORT_FORMATS)})")
    return writers[suffix](systems, source)
