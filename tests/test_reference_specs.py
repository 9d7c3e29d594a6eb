"""One place per reference kind: the typed specs (reference/specs.py) and their closed forms.

The pipeline (``make_reference``), the batch engine (``ReferenceSpec``) and the compiled
kernels all go through :func:`~balbot_cli.reference.reference_spec`; the closed forms of
``reference/shapes.py`` are the ones the single run calls and the kernels compile (the C
export's generators are held to them in ``tests/test_export_c.py``, through
``make_reference``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from balbot_cli.config import load_config
from balbot_cli.pipeline import make_reference
from balbot_cli.reference import SPECS, CircleSpec, circle_kin, figure8_kin, line_kin, reference_spec
from balbot_cli.simulation.batch import ReferenceSpec

OPTIONS = {
    "circle": (("center", (0.3, -1.0)), ("radius", 1.7), ("speed", -0.8)),
    "line": (("start", (1.0, -2.0)), ("heading", 0.4), ("speed", 1.1)),
    "figure8": (("center", (0.5, 0.25)), ("size", 1.5), ("period", 11.0)),
    "waypoints": (("points", ((0.0, 0.0, 0.0), (2.0, 1.0, 0.0), (4.0, 2.0, 1.0), (6.0, 2.0, 1.0), (8.0, 3.0, 2.0))),),
}


@pytest.mark.parametrize(("kin", "p"), [(circle_kin, (0.3, -1.0, 1.7, -0.8)), (line_kin, (1.0, -2.0, 0.4, 1.1)),
                                         (figure8_kin, (0.5, 0.25, 1.5, 11.0))])  # fmt: skip
def test_closed_forms_are_position_and_its_derivatives(kin, p):
    """Each derivative a closed form returns is the central difference of the one before it
    (velocity of the position, acceleration of the velocity, jerk of the acceleration)."""
    h = 1e-5
    for t in np.linspace(0.0, 9.0, 19):
        lo, hi = np.array(kin(t - h, p)), np.array(kin(t + h, p))
        here = np.array(kin(t, p))
        for k in range(3):  # (x, y) pairs: position, velocity, acceleration, jerk
            fd = (hi[2 * k : 2 * k + 2] - lo[2 * k : 2 * k + 2]) / (2 * h)
            np.testing.assert_allclose(here[2 * k + 2 : 2 * k + 4], fd, rtol=1e-6, atol=1e-6)


def test_an_array_of_parameters_gives_the_tuples_numbers():
    """The kernels pass the parameters as an array, the single run as a tuple: the same floats."""
    p = (0.3, -1.0, 1.7, -0.8)
    assert circle_kin(2.5, np.array(p)) == circle_kin(2.5, p)


@pytest.mark.slow
@pytest.mark.parametrize("kind", sorted(SPECS))
def test_every_path_to_a_reference_is_the_kinds_spec(kind, tmp_path):
    """make_reference (the configured scenario), ReferenceSpec.reference (the batch's) and the
    spec's own reference give the same numbers; the kernel evaluates the same (1e-12)."""
    from balbot_cli.simulation._batch_kernel import ref_raw

    spec = reference_spec(kind, OPTIONS[kind])
    assert type(spec) is SPECS[kind] and spec.kind == kind
    example = (Path(__file__).resolve().parents[1] / "examples" / "robot.toml").read_text(encoding="utf-8")
    (tmp_path / "balbot.toml").write_text(example + "\n" + _scenario_toml(kind, spec, tmp_path), encoding="utf-8")
    scenario = load_config(tmp_path / "balbot.toml").scenario("s")
    refs = [make_reference(scenario), ReferenceSpec(kind=kind, options=OPTIONS[kind]).reference(), spec.reference()]
    arrays = spec.kernel_arrays()
    assert arrays[0] == spec.code
    for t in np.linspace(0.0, 8.0, 33):
        want = refs[2].raw(float(t))
        for ref in refs[:2]:
            assert ref.raw(float(t)) == want
        np.testing.assert_allclose(ref_raw(*arrays, float(t)), want, rtol=1e-12, atol=1e-12)


def _scenario_toml(kind: str, spec, folder: Path) -> str:
    """The scenario ``s`` of ``kind`` with OPTIONS (a waypoint CSV written into ``folder``)."""
    lines = ["[scenarios.s]", f'reference = "{kind}"', "duration = 8.0"]
    if kind == "waypoints":
        (folder / "path.csv").write_text("t,x,y\n" + "".join(f"{t},{x},{y}\n" for t, x, y in spec.points))
        lines.append('file = "path.csv"')
    else:
        for key, value in OPTIONS[kind]:
            lines.append(f"{key} = {list(value) if isinstance(value, tuple) else value}")
    return "\n".join([*lines, "[scenarios.s.initial]", "x = 0.0", "y = 0.0"]) + "\n"


def test_unknown_kinds_and_options_are_refused():
    with pytest.raises(ValueError, match="unknown reference kind 'spiral'"):
        reference_spec("spiral", ())
    with pytest.raises(ValueError, match="takes center, radius, speed"):
        reference_spec("circle", (("center", (0.0, 0.0)), ("radius", 1.0)))
    assert CircleSpec(center=(0.0, 1.0), radius=2.0, speed=0.5).params() == (0.0, 1.0, 2.0, 0.5)
