"""The loops as systems: ``balbot analyze --export`` (.json, .npz, .mat) and control.StateSpace.

Each file is read back with the format's own reader (json, numpy.load without pickles,
scipy.io.loadmat), rebuilt as a python-control system, and compared with the analysis
through python-control's own functions (feedback poles, stability_margins).
"""

from __future__ import annotations

import json

import control
import numpy as np
import pytest
import scipy.io
from typer.testing import CliRunner

from balbot_cli import analysis as an
from balbot_cli.cli.app import app
from balbot_cli.config import default_config_text, loads_config
from balbot_cli.pipeline import analyze_config
from balbot_cli.present.export import export_bytes

runner = CliRunner()
TS, DELAY = 0.01, 0.002


def sampled_text() -> str:
    text = default_config_text()
    return text.replace("\nv0 = 0.0", f"\nv0 = 0.0\nsample_time = {TS}\ndelay = {DELAY}", 1)


@pytest.fixture(scope="module")
def analysis():
    return analyze_config(loads_config(sampled_text()), loci=False)


@pytest.fixture(scope="module")
def systems(analysis):
    return an.loop_systems(analysis)


def _read(path):
    """{name: (A, B, C, D, dt, states, inputs, outputs)} from a file, by the format's own reader."""
    out = {}
    if path.suffix == ".json":
        data = json.loads(path.read_text(encoding="utf-8"))
        assert data["format"] == "balbot-systems/1"
        for name, s in data["systems"].items():
            out[name] = (
                *tuple(np.array(s[k], dtype=float) for k in "ABCD"),
                0.0 if s["dt"] is None else s["dt"],
                s["states"],
                s["inputs"],
                s["outputs"],
                s["state_units"],
            )
    elif path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            names = sorted({k.split(".")[0] for k in z.files if "." in k})
            for name in names:
                out[name] = (
                    *tuple(np.array(z[f"{name}.{k}"]) for k in "ABCD"),
                    float(z[f"{name}.dt"]),
                    [str(s) for s in z[f"{name}.states"]],
                    [str(s) for s in z[f"{name}.inputs"]],
                    [str(s) for s in z[f"{name}.outputs"]],
                    [str(s) for s in z[f"{name}.state_units"]],
                )
    else:
        m = scipy.io.loadmat(str(path), simplify_cells=True)
        for name in [k for k in m if not k.startswith("__") and isinstance(m[k], dict)]:
            s = m[name]

            def cell(v):
                return [v] if isinstance(v, str) else [str(x) for x in np.atleast_1d(v)]

            def mat(v, shape):
                return np.array(v, dtype=float).reshape(shape)

            n, k, p = len(cell(s["StateName"])), len(cell(s["InputName"])), len(cell(s["OutputName"]))
            out[name] = (
                mat(s["A"], (n, n)),
                mat(s["B"], (n, k)),
                mat(s["C"], (p, n)),
                mat(s["D"], (p, k)),
                float(s["Ts"]),
                cell(s["StateName"]),
                cell(s["InputName"]),
                cell(s["OutputName"]),
                cell(s["StateUnit"]),
            )
    return out


@pytest.mark.parametrize("suffix", [".json", ".npz", ".mat"])
def test_reloaded_systems_have_the_analysed_eigenvalues_and_margins(tmp_path, analysis, systems, suffix):
    f = tmp_path / f"loops{suffix}"
    f.write_bytes(export_bytes(systems, suffix, "test"))
    loaded = _read(f)
    assert set(loaded) == {"tilt", "yaw", "tilt_sampled", "yaw_sampled", "cascade", "cascade_closed"}
    loops = {"tilt": analysis.tilt, "yaw": analysis.yaw, "tilt_sampled": analysis.tilt_sampled}
    loops["yaw_sampled"] = analysis.yaw_sampled
    for name, la in loops.items():
        A, B, C, D, dt, states, inputs, outputs, units = loaded[name]
        L = control.ss(A, B, C, D, dt, states=states, inputs=inputs, outputs=outputs)
        assert L.dt == (TS if name.endswith("sampled") else 0)
        assert L.state_labels == list(systems[name].states) and units == list(systems[name].state_units)
        # closed by negative unity feedback: python-control's feedback poles are the analysis poles
        cl = control.feedback(L, 1)
        np.testing.assert_allclose(np.sort_complex(cl.poles()), np.sort_complex(la.poles), rtol=1e-9, atol=1e-9)
        # python-control's margins of the reloaded loop agree with balbot's
        gm, pm, _, wpc, wgc = control.stability_margins(L)[:5]
        m = la.margins
        assert pm == pytest.approx(m.phase_margin_deg, rel=1e-6)
        assert wgc == pytest.approx(m.gain_crossover_rad_s, rel=1e-6)
        # python-control gives one gain margin, the upper or (for the unstable tilt plant) the lower
        ours = [g for g in (m.gain_margin, m.gain_margin_lower) if g is not None and np.isfinite(g)]
        if ours and not np.isfinite(gm) and L.dt:
            # python-control does not count the phase crossover at the Nyquist frequency itself
            # (a sampled integrator reaches -180 deg exactly there): check it with evalfr at z = -1
            assert abs(complex(np.squeeze(control.evalfr(L, -1.0)))) == pytest.approx(1.0 / m.gain_margin, rel=1e-9)
            assert m.phase_crossover_rad_s == pytest.approx(np.pi / L.dt, rel=1e-9)
        elif ours:
            assert any(gm == pytest.approx(g, rel=1e-5) for g in ours), (name, gm, ours)
            assert any(
                wpc == pytest.approx(w, rel=1e-5) for w in (m.phase_crossover_rad_s, m.phase_crossover_lower_rad_s) if w
            )
        else:
            assert not np.isfinite(gm)
    # the cascade: closing both broken inputs gives the Jacobian's eigenvalues
    A, B, C, D, dt, states, inputs, outputs, _ = loaded["cascade"]
    assert inputs == ["u1", "u2"] and outputs == ["y_u1", "y_u2"] and dt == 0
    cl = control.feedback(control.ss(A, B, C, D), np.eye(2))
    np.testing.assert_allclose(
        np.sort_complex(cl.poles()), np.sort_complex(analysis.cascade.eigenvalues), rtol=1e-7, atol=1e-6
    )
    A = loaded["cascade_closed"][0]
    np.testing.assert_allclose(np.asarray(A), np.asarray(analysis.cascade.jacobian), rtol=0, atol=0)


def test_python_api_returns_named_statespaces(analysis):
    ss = an.statespaces(analysis)
    tilt = ss["tilt"]
    assert isinstance(tilt, control.StateSpace)
    assert tilt.state_labels == ["alpha", "alpha_dot", "v"]
    assert tilt.input_labels == ["u2"] and tilt.output_labels == ["y_u2"]
    assert ss["tilt_sampled"].dt == TS and ss["tilt_sampled"].state_labels[-1] == "u2[k-1]"
    assert ss["yaw"].input_labels == ["w"]
    # the yaw loop is k/s (eq. 29 after the linearisation of eq. 27)
    k = analysis.yaw_k
    assert complex(np.squeeze(control.evalfr(ss["yaw"], 2j))) == pytest.approx(k / 2j)
    # a user continues in python-control: the closed cascade from a torque disturbance to the states
    closed = ss["cascade_closed"]
    assert closed.output_labels[0] == "e_along" and closed.input_labels == ["du1", "du2"]
    np.testing.assert_allclose(
        np.sort_complex(closed.poles()), np.sort_complex(analysis.cascade.eigenvalues), rtol=1e-9, atol=1e-9
    )


def test_export_bytes_are_deterministic(systems):
    for suffix in (".json", ".npz", ".mat"):
        assert export_bytes(systems, suffix, "x") == export_bytes(systems, suffix, "x")
    assert export_bytes(systems, ".mat", "x")[:24] == b"MATLAB 5.0 MAT-file, wri"


@pytest.mark.slow
def test_cli_export_and_errors(tmp_path):
    cfg = tmp_path / "s.toml"
    cfg.write_text(sampled_text(), encoding="utf-8")
    f = tmp_path / "out" / "loops.mat"
    res = runner.invoke(app, ["analyze", "--config", str(cfg), "--export", str(f), "--json"])
    assert res.exit_code == 0, res.output
    assert "exported 6 systems" in res.stderr
    json.loads(res.stdout)  # stdout stays one JSON object
    assert set(_read(f)) >= {"tilt", "tilt_sampled", "cascade"}
    # no sample time: no sampled loops
    g = tmp_path / "c.json"
    assert runner.invoke(app, ["analyze", "--export", str(g)]).exit_code == 0
    assert set(json.loads(g.read_text())["systems"]) == {"tilt", "yaw", "cascade", "cascade_closed"}
    folder = tmp_path / "dir.json"
    folder.mkdir()
    for bad, needle in ((tmp_path / "x.txt", "unknown format '.txt'"), (folder, "is a folder")):
        res = runner.invoke(app, ["analyze", "--export", str(bad)])
        assert res.exit_code == 2 and needle in res.stderr and res.stderr.count("\n") == 1
