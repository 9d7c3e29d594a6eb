"""Batch closed-loop simulation: many robots through one scenario, compiled (numba).

The same closed loop as :mod:`balbot_cli.simulation.continuous`: the outer law
(:func:`~balbot_cli.controller.outer.outer_core`, eqs. 14-25), the inner law
(:func:`~balbot_cli.controller.inner.inner_core`, eqs. 26-32 with the corrected 2r/b)
and the plant (:func:`~balbot_cli.model.dynamics.dynamics_core`, eqs. 12-13) are the
very functions the single run uses, compiled by ``numba.njit``; nothing is re-typed.
Around them sits an adaptive Dormand-Prince 5(4) stepper (the coefficients, error norm
and step-size rule of scipy's ``RK45``, with its free 4th-order dense output) with the
same two events as the single run:

* the sgn(d_v) switch of eq. (23): located where ``d_v + offset`` crosses zero in the
  direction that leaves the current side (offset :data:`SWITCH_HYSTERESIS`, the single
  run's constant), by bisection on the dense output; the integration restarts there
  with the other sign, so no step straddles the jump;
* the fall: ``|alpha|`` reaching the fall limit ends the run (terminal).

The metrics are those of :func:`~balbot_cli.simulation.metrics.compute_metrics`, with
the same definitions, taken from the same output grid (``output_dt``), so that a batch
run agrees with the single run of the same robot to the solvers' accuracy (a test checks
1e-6 on a random subset).

numba is imported only when this module is (``balbot robust`` and the benchmarks), so
``balbot --help`` and the other commands never pay for it. Compiled code is cached on
disk (``cache=True``). numba invalidates a cache entry only when the file of the cached
function changes, not when a function it calls does; the kernel is therefore built as a
closure over a digest of the sources of every function it compiles (numba hashes
closure variables into the cache key), so editing ``outer_core`` recompiles it.
"""

from __future__ import annotations

import hashlib
import inspect
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..controller import ControlLaw, InnerConstants, OuterLoop, inner_constants
from ..controller import inner as _inner_mod
from ..controller import outer as _outer_mod
from ..model import dynamics as _dynamics_mod
from ..model import model_constants
from ..model import state as _state_mod
from ..reference import Reference, RefSpec, reference_spec
from ..reference import base as _ref_base_mod
from ..reference import shapes as _ref_shapes_mod
from ..reference import specs as _ref_specs_mod
from ..reference import waypoints as _waypoints_mod
from ..reference.specs import KernelArrays
from . import signals as _signals_mod
from . import tables as _tables_mod
from .continuous import MAX_SWITCHES, SWITCH_HYSTERESIS
from .metrics import SETTLE_RADIUS, Metrics
from .plan import output_grid, run_plan
from .settings import SimulationSettings
from .tables import (
    METRIC_COLUMNS,
    N_INNER,
    N_MODEL,
    N_OUTER,
    N_STATES,
    OUTER_FIELDS,
    STATUS_CHATTER,
    STATUS_OK,
    STATUS_STALLED,
    STATUS_STEP,
)

__all__ = [
    "METRIC_COLUMNS",
    "STATUS_CHATTER",
    "STATUS_OK",
    "STATUS_STALLED",
    "STATUS_STEP",
    "BatchResult",
    "ReferenceSpec",
    "batch_constants",
    "kernel_args",
    "kernel_cached",
    "kernel_loaded",
    "kernel_threads",
    "outer_table",
    "output_grid",
    "run_rows",
    "simulate_batch",
    "simulate_batch_arrays",
]


@dataclass(frozen=True, kw_only=True)
class ReferenceSpec:
    """A reference trajectory described by its kind and numbers (what the kernel evaluates).

    Attributes
    ----------
    kind : str
        ``circle`` (center, radius m, speed m/s), ``line`` (start m, heading rad, speed
        m/s; speed 0 holds a point), ``figure8`` (center m, size m, period s) or
        ``waypoints`` (points ``(t, x, y)``, s, m, m).
    options : tuple of (str, value)
        The parameters, by the names of :mod:`balbot_cli.reference.shapes`.
    """

    kind: str
    options: tuple[tuple[str, Any], ...]

    def opt(self, key: str) -> Any:
        """One parameter."""
        return dict(self.options)[key]

    @property
    def spec(self) -> RefSpec:
        """The typed spec of the kind (:func:`~balbot_cli.reference.reference_spec`)."""
        return reference_spec(self.kind, self.options)

    def reference(self) -> Reference:
        """The single-run :class:`~balbot_cli.reference.Reference` of the same trajectory."""
        return self.spec.reference()

    def arrays(self) -> KernelArrays:
        """``(kind code, params, breaks, coeffs, heading grid, held heading)`` for the kernel
        (:meth:`~balbot_cli.reference.CircleSpec.kernel_arrays`)."""
        return self.spec.kernel_arrays()


def shared_outer(laws: Sequence[ControlLaw]) -> OuterLoop:
    """The outer gains every law of a batch shares (the kernels take one set).

    Raises
    ------
    ValueError
        When the laws differ in their outer gains.
    """
    outers = {law.outer for law in laws}
    if len(outers) != 1:
        raise ValueError("every law of a batch must share the outer gains")
    (o,) = outers
    return o


def outer_table(outer: OuterLoop) -> np.ndarray:
    """The outer gains as the kernels take them (:data:`~.tables.OUTER_FIELDS`)."""
    return np.array([float(getattr(outer, f)) for f in OUTER_FIELDS])


def batch_constants(laws: Sequence[ControlLaw]) -> tuple[np.ndarray, np.ndarray]:
    """Per-law constant tables ``(model, inner)`` from the single run's own constant builders.

    Rows are :func:`~balbot_cli.model.model_constants` of each robot and
    :func:`~balbot_cli.controller.inner_constants` of each law (``feedforward`` as 0/1,
    an unlimited torque as ``inf``).
    """
    mc = np.empty((len(laws), N_MODEL))
    ic = np.empty((len(laws), N_INNER))
    lim = InnerConstants._fields.index("lim")
    for i, law in enumerate(laws):
        mc[i] = model_constants(law.robot)
        c = inner_constants(law)
        ic[i] = [*c[:lim], math.inf if c.lim is None else c.lim, *c[lim + 1 :]]
    return mc, ic


@dataclass(frozen=True, kw_only=True)
class BatchResult:
    """Metrics of many runs of one scenario (one row per robot).

    Attributes
    ----------
    table : numpy.ndarray, shape (n, len(METRIC_COLUMNS))
        The kernel's metric table (read-only); ``nan`` stands for ``None``.
    final_state : numpy.ndarray, shape (n, 8)
        State at the last logged sample (the fall point for a robot that fell).
    """

    table: np.ndarray
    final_state: np.ndarray
    columns: tuple[str, ...] = field(default=METRIC_COLUMNS)

    def __len__(self) -> int:
        return int(self.table.shape[0])

    def column(self, name: str) -> np.ndarray:
        """One metric for every robot."""
        col: np.ndarray = self.table[:, self.columns.index(name)]
        return col

    @property
    def fell(self) -> np.ndarray:
        """Whether each robot fell (bool)."""
        return np.asarray(self.column("fell") != 0.0, dtype=bool)

    @property
    def status(self) -> np.ndarray:
        """:data:`STATUS_OK`, :data:`STATUS_CHATTER` or :data:`STATUS_STEP` per robot."""
        return self.column("status").astype(int)

    def metrics(self, i: int) -> Metrics:
        """Robot ``i``'s :class:`~balbot_cli.simulation.Metrics` (as the single run gives them)."""
        row = dict(zip(self.columns, self.table[i].tolist(), strict=True))

        def opt(v: float) -> float | None:
            return None if math.isnan(v) else float(v)

        return Metrics(
            max_tilt_deg=row["max_tilt_deg"],
            rms_error=row["rms_error"],
            final_error=row["final_error"],
            settling_time=opt(row["settling_time"]),
            peak_torque=row["peak_torque"],
            peak_torque_requested=row["peak_torque_requested"],
            min_v=row["min_v"],
            saturated_time=row["saturated_time"],
            fell=row["fell"] != 0.0,
            fell_at=opt(row["fell_at"]),
            switches=int(row["switches"]),
        )


def simulate_batch(
    *,
    laws: Sequence[ControlLaw],
    reference: ReferenceSpec,
    x0: np.ndarray,
    duration: float,
    settings: SimulationSettings,
) -> BatchResult:
    """Simulate each law from its initial state through one reference (compiled).

    Parameters
    ----------
    laws : sequence of ControlLaw
        One robot and controller per run; all must share the outer gains.
    reference : ReferenceSpec
        The reference trajectory.
    x0 : numpy.ndarray, shape (n, 8)
        Initial states.
    duration : float
        End time, s.
    settings : SimulationSettings
        Tolerances, fall limit and output spacing (``method`` is not used: the batch
        stepper is Dormand-Prince 5(4) at the same ``rtol``/``atol``).
    """
    if not laws:
        return BatchResult(table=np.zeros((0, len(METRIC_COLUMNS))), final_state=np.zeros((0, N_STATES)))
    o = shared_outer(laws)
    mc, ic = batch_constants(laws)
    return simulate_batch_arrays(
        mc=mc,
        ic=ic,
        outer=outer_table(o),
        reference=reference,
        x0=x0,
        duration=duration,
        settings=settings,
    )


def simulate_batch_arrays(
    *,
    mc: np.ndarray,
    ic: np.ndarray,
    outer: np.ndarray,
    reference: ReferenceSpec,
    x0: np.ndarray,
    duration: float,
    settings: SimulationSettings,
) -> BatchResult:
    """:func:`simulate_batch` on constant tables (:func:`batch_constants`); the chunk API."""
    args = kernel_args(
        mc=mc, ic=ic, outer=outer, reference=reference, x0=x0, duration=duration, settings=settings, log=False
    )
    table, final, *_ = run_rows(_kernel(), args, PER_ROBOT)
    table.setflags(write=False)
    final.setflags(write=False)
    return BatchResult(table=table, final_state=final)


PER_ROBOT = ("mc", "ic", "x0")
"""The batch kernel's arguments with one row per robot (:func:`run_rows` splits them)."""
CHUNKS_PER_THREAD = 4
"""Chunks of robots per thread (:func:`run_rows`): runs differ in cost, so that a thread that
drew cheap robots takes another chunk rather than waiting for the others."""


def kernel_threads() -> int:
    """Threads :func:`run_rows` runs a kernel on: ``NUMBA_NUM_THREADS`` when set, else the
    cores this process may use."""
    env = os.environ.get("NUMBA_NUM_THREADS", "")
    if env.isdigit() and int(env) > 0:
        return int(env)
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def run_rows(kernel: Any, args: Sequence[Any], per_robot: Sequence[str]) -> tuple[np.ndarray, ...]:
    """``kernel(*args)`` for every robot, its rows split into chunks run on threads.

    The kernels are compiled without ``parallel`` (its loop is compiled, optimised and
    emitted as machine code four times more, with everything it calls) and release the
    GIL (``nogil``): each thread runs the kernel on its own rows of the arguments named
    ``per_robot`` (by the kernel's own parameter names) and the results are stacked in
    order. Every robot is computed alone, so the result does not depend on the number of
    threads or chunks.
    """
    names = kernel.py_func.__code__.co_varnames[: kernel.py_func.__code__.co_argcount]
    rows = [names.index(name) for name in per_robot]
    (n,) = {len(args[k]) for k in rows}  # every per-robot argument has one row per robot
    threads = min(kernel_threads(), n)
    if threads <= 1:
        return tuple(kernel(*args))
    chunks = min(n, threads * CHUNKS_PER_THREAD)
    edges = np.linspace(0, n, chunks + 1).round().astype(int)

    def part(a: int, b: int) -> tuple[np.ndarray, ...]:
        sliced = [arg[a:b] if k in rows else arg for k, arg in enumerate(args)]
        return tuple(kernel(*sliced))

    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=threads) as pool:
        parts = list(pool.map(part, edges[:-1], edges[1:]))
    return tuple(np.concatenate(out, axis=0) for out in zip(*parts, strict=True))


def kernel_args(
    *,
    mc: np.ndarray,
    ic: np.ndarray,
    outer: np.ndarray,
    reference: ReferenceSpec,
    x0: np.ndarray,
    duration: float,
    settings: SimulationSettings,
    log: bool,
) -> tuple[Any, ...]:
    """The kernel's arguments, always of the same types (fresh writable C-contiguous float
    arrays, Python floats and ints): one compiled signature serves every call, and
    :func:`kernel_cached` can ask numba's cache for exactly that signature."""

    def arr(a: Any) -> np.ndarray:
        return np.array(a, dtype=float, order="C")  # a copy: writable (numba types read-only arrays apart)

    kind, rp, wx, wc, hg, hv = reference.arrays()
    plan = run_plan(settings, duration)
    x0 = arr(np.atleast_2d(np.asarray(x0, dtype=float)))
    if x0.shape != (mc.shape[0], N_STATES):
        raise ValueError(f"x0 must have shape ({mc.shape[0]}, {N_STATES}), got {x0.shape}")
    return (
        arr(mc),
        arr(ic),
        arr(outer),
        int(kind),
        arr(rp),
        arr(wx),
        arr(wc),
        arr(hg),
        arr(hv),
        x0,
        arr(plan.grid),
        plan.duration,
        plan.rtol,
        plan.atol,
        float(plan.fall),
        float(SWITCH_HYSTERESIS),
        int(MAX_SWITCHES),
        int(plan.budget),
        float(SETTLE_RADIUS),
        bool(log),
    )


_DIGEST_MODULES = (
    _outer_mod,
    _inner_mod,
    _dynamics_mod,
    _state_mod,
    _ref_base_mod,
    _waypoints_mod,
    _ref_shapes_mod,
    _ref_specs_mod,
    _signals_mod,
    _tables_mod,
)
"""The modules whose functions or constants the kernel compiles in (besides its own file)."""
KERNEL_FILES = ("_stepper.py", "_batch_kernel.py")
"""The numba modules of this folder the kernels compile (read as files: importing them imports numba)."""


def source_digest(modules: Sequence[Any], files: Sequence[str] = KERNEL_FILES) -> str:
    """Digest of the sources of ``modules`` and of this folder's ``files`` (ties a kernel's
    numba cache entry to everything it compiles: numba itself only checks the kernel's file)."""
    h = hashlib.sha256()
    for mod in modules:
        h.update(inspect.getsource(mod).encode("utf-8"))
    for name in files:
        h.update((Path(__file__).parent / name).read_bytes())
    return h.hexdigest()


def _source_digest() -> str:
    """Digest of every source the kernel compiles."""
    return source_digest(_DIGEST_MODULES)


KERNEL_INDEX_PATTERN = "_batch_kernel.make_kernel.locals.kernel-*.py{major}{minor}*.nbi"
"""numba's index file of the kernel (``<module>.<qualname>-<line>.py<version><abiflags>.nbi``)."""


def _cache_folder() -> Path | None:
    """The folder numba caches the kernel in, found as numba finds it but without importing it.

    numba takes the first locator that works: ``NUMBA_CACHE_DIR`` (a sub-folder named
    after the source folder and the SHA-1 of its path), else ``__pycache__`` beside the
    source when writable, else the user-wide cache folder (Linux and macOS here; ``None``
    elsewhere: ask numba). A folder this gets wrong can only make :func:`kernel_cached`
    answer "not cached", never "cached" (numba itself has the last word).
    """
    src = os.path.abspath(os.path.join(os.path.dirname(__file__), "_batch_kernel.py"))
    folder = os.path.dirname(src)
    sub = "_".join([os.path.basename(folder), hashlib.sha1(folder.encode()).hexdigest()])
    env = os.environ.get("NUMBA_CACHE_DIR", "")
    if env:
        return Path(env) / sub
    pycache = Path(folder) / "__pycache__"
    if os.access(pycache if pycache.exists() else folder, os.W_OK):
        return pycache
    if sys.platform.startswith("linux"):
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    else:
        return None
    return base / "numba" / sub


def kernel_loaded() -> bool:
    """Whether the kernel is compiled or loaded in this process already (a call costs no start-up)."""
    return "numba" in sys.modules and _kernel.cache_info().currsize > 0 and bool(_kernel().signatures)


def kernel_cached() -> bool:
    """Whether calling the kernel now costs no compilation (numba's disk cache has it).

    True when the kernel was compiled or loaded in this process, or numba's cache index
    holds an entry for the kernel's one signature (:func:`kernel_args`) on this machine
    (CPU name and features, numba version, the kernel's code and the digest of the sources
    it compiles). Nothing is compiled or loaded; without an index file at all, numba is not
    even imported (importing it costs a noticeable part of a command's start-up). Any surprise (a numba whose internals
    differ) answers False: the caller then takes the scipy path, never a compilation.
    """
    if kernel_loaded():
        return True
    folder = _cache_folder()
    pattern = KERNEL_INDEX_PATTERN.format(major=sys.version_info.major, minor=sys.version_info.minor)
    if "numba" not in sys.modules and folder is not None and not any(folder.glob(pattern)):
        return False
    try:
        kernel = _kernel()
        probe = kernel_args(
            mc=np.zeros((1, N_MODEL)),
            ic=np.zeros((1, N_INNER)),
            outer=np.zeros(N_OUTER),
            reference=ReferenceSpec(kind="circle", options=(("center", (0.0, 0.0)), ("radius", 1.0), ("speed", 1.0))),
            x0=np.zeros((1, N_STATES)),
            duration=1.0,
            settings=SimulationSettings(),
            log=True,
        )
        sig = tuple(kernel.typeof_pyval(a) for a in probe)
        cache = kernel._cache
        key = cache._index_key(sig, kernel.targetctx.codegen())
        name = cache._cache_file._load_index().get(key)
        return name is not None and os.path.isfile(os.path.join(cache.cache_path, name))
    except Exception:  # numba internals moved: say "not cached" (the safe answer)
        return False


@lru_cache(maxsize=1)
def _kernel() -> Any:
    """The compiled batch kernel (built and loaded from numba's disk cache once per process)."""
    from ._batch_kernel import make_kernel

    return make_kernel(_source_digest())
