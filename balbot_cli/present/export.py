"""The analysed loops as files: ``balbot analyze --export FILE`` (.json, .npz or .mat).

Every format holds, for each system of :func:`balbot_cli.analysis.loop_systems`, the
matrices A, B, C, D, the sample time (``dt``: JSON null / 0 for a continuous system, as
MATLAB's ``Ts``), the state, input and output names and their units, and a description.

* ``.json``: ``{"format": "balbot-systems/1", "source": ..., "systems": {name: {...}}}``.
* ``.npz``: arrays ``<name>.A``, ``<name>.B``, ``<name>.C``, ``<name>.D``, ``<name>.dt``
  and string arrays ``<name>.states``, ``<name>.state_units``, ... (no pickles:
  ``numpy.load(f)`` reads it with ``allow_pickle=False``); ``format`` and ``source``.
* ``.mat`` (MATLAB 5, :func:`scipy.io.savemat`): one struct per system with fields A, B,
  C, D, Ts, StateName, StateUnit, InputName, InputUnit, OutputName, OutputUnit (cell
  arrays), Description, so that ``ss(s.A, s.B, s.C, s.D, s.Ts, 'StateName', s.StateName,
  ...)`` rebuilds it in MATLAB.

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

__all__ = ["EXPORT_FORMATS", "export_bytes"]

EXPORT_FORMATS = (".json", ".npz", ".mat")
"""File suffixes ``balbot analyze --export`` writes."""

_MAT_HEADER = b"MATLAB 5.0 MAT-file, written by balbot (balbot-systems/1)"


def _json(systems: Mapping[str, LinearSystem], source: str) -> bytes:
    data = {
        "format": SYSTEMS_FORMAT,
        "source": source,
        "systems": {name: s.as_dict() for name, s in systems.items()},
    }
    return (json.dumps(data, indent=2, allow_nan=False) + "\n").encode("utf-8")


def _npz(systems: Mapping[str, LinearSystem], source: str) -> bytes:
    arrays: dict[str, np.ndarray] = {"format": np.array(SYSTEMS_FORMAT), "source": np.array(source)}
    for name, s in systems.items():
        for key in ("A", "B", "C", "D"):
            arrays[f"{name}.{key}"] = np.array(getattr(s, key))
        arrays[f"{name}.dt"] = np.array(0.0 if s.dt is None else s.dt)
        arrays[f"{name}.description"] = np.array(s.description)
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

    data: dict[str, Any] = {"format": SYSTEMS_FORMAT, "source": source}
    for name, s in systems.items():
        data[name] = {
            "A": np.array(s.A),
            "B": np.array(s.B),
            "C": np.array(s.C),
            "D": np.array(s.D),
            "Ts": 0.0 if s.dt is None else float(s.dt),
            "StateName": _cell(s.states),
            "StateUnit": _cell(s.state_units),
            "InputName": _cell(s.inputs),
            "InputUnit": _cell(s.input_units),
            "OutputName": _cell(s.outputs),
            "OutputUnit": _cell(s.output_units),
            "Description": s.description,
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
