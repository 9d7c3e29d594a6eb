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
        assert data["format"] == "balbot-systems/2"
        for name, s in data["systems"].items():
            assert isinstance(s["dt"], float)  # 0 when continuous, never null ("unspecified")
            n, k, p = len(s["states"]), len(s["inputs"]), len(s["outputs"])
            shapes = {"A": (n, n), "B": (n, k), "C": (p, n), "D": (p, k)}
            out[name] = (
                *tuple(np.array(s[key], dtype=float).reshape(shape) for key, shape in shapes.items()),
                s["dt"],
                s["states"],
                s["inputs"],
                s["outputs"],
                s["state_units"],
                {"feedback_sign": s["feedback_sign"], "delay": s["delay_s"], "marginal": s["marginal_modes"]},
            )
    elif path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            assert str(z["balbot_format"]) == "balbot-systems/2"
            names = sorted({k.split(".")[0] for k in z.files if "." in k})
            for name in names:
                out[name] = (
                    *tuple(np.array(z[f"{name}.{k}"]) for k in "ABCD"),
                    float(z[f"{name}.dt"]),
                    [str(s) for s in z[f"{name}.states"]],
                    [str(s) for s in z[f"{name}.inputs"]],
                    [str(s) for s in z[f"{name}.outputs"]],
                    [str(s) for s in z[f"{name}.state_units"]],
                    {
                        "feedback_sign": int(z[f"{name}.feedback_sign"]),
                        "delay": float(z[f"{name}.delay_s"]),
                        "marginal": np.array(z[f"{name}.marginal_modes"]).tolist(),
                    },
                )
    else:
        m = scipy.io.loadmat(str(path), simplify_cells=True)
        top = {k for k in m if not k.startswith("__")}
        assert not top & {"format", "source"} and m["balbot_format"] == "balbot-systems/2"
        for name in [k for k in top if isinstance(m[k], dict)]:
            s = m[name]

            def cell(v):
                if isinstance(v, str):
                    return [v]
                return [str(x) for x in np.atleast_1d(v)] if np.size(v) else []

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
                {
                    "feedback_sign": int(s["FeedbackSign"]),
                    "delay": float(s["DelayInStates"]),
                    "marginal": np.array(s["MarginalModes"], dtype=float).reshape(-1, 2).tolist(),
                },
            )
    return out


ALL = {
    "tilt", "yaw_inner", "tilt_closed", "yaw_closed", "tilt_sampled", "yaw_inner_sampled", "loop_u1", "loop_u2",
    "loop_u1_sampled", "loop_u2_sampled", "cascade", "cascade_sampled", "cascade_closed", "plant", "controller",
}  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("suffix", [".json", ".npz", ".mat"])
def test_reloaded_systems_have_the_analysed_eigenvalues_and_margins(tmp_path, analysis, systems, suffix):
    f = tmp_path / f"loops{suffix}"
    f.write_bytes(export_bytes(systems, suffix, "test"))
    loaded = _read(f)
    assert set(loaded) == ALL
    loops = {"tilt": analysis.tilt, "yaw_inner": analysis.yaw, "tilt_sampled": analysis.tilt_sampled}
    loops["yaw_inner_sampled"] = analysis.yaw_sampled
    loops.update(zip(("loop_u1", "loop_u2"), analysis.cascade.loops, strict=True))
    loops.update(zip(("loop_u1_sampled", "loop_u2_sampled"), analysis.cascade_sampled, strict=True))
    for name, la in loops.items():
        A, B, C, D, dt, states, inputs, outputs, units, extra = loaded[name]
        L = control.ss(A, B, C, D, dt, states=states, inputs=inputs, outputs=outputs)
        sampled = name.endswith("sampled")
        assert L.dt == (TS if sampled else 0) and L.isdtime(strict=True) == sampled
        assert L.state_labels == list(systems[name].states) and units == list(systems[name].state_units)
        assert extra["feedback_sign"] == -1 and extra["delay"] == (DELAY if sampled else 0.0)
        # closed by its feedback sign: python-control's feedback poles are the analysis poles
        cl = control.feedback(L, 1, sign=extra["feedback_sign"])
        np.testing.assert_allclose(np.sort_complex(cl.poles()), np.sort_complex(la.poles), rtol=1e-9, atol=1e-9)
        m = la.margins
        if name.startswith("loop_") and sampled:
            # python-control's polynomial margins lose the sampled cascade (three poles at z = 1):
            # its frequency response at balbot's crossovers instead
            for wc, pmi in zip(m.gain_crossovers_rad_s, m.phase_margins_deg, strict=True):
                Lc = complex(np.squeeze(control.evalfr(L, np.exp(1j * wc * TS))))
                assert abs(Lc) == pytest.approx(1.0, abs=1e-6)
                assert np.degrees(np.angle(-Lc)) == pytest.approx(pmi, abs=1e-5)
            continue
        # python-control's margins of the reloaded loop agree with balbot's
        gm, pm, _, wpc, wgc = control.stability_margins(L)[:5]
        assert pm == pytest.approx(m.phase_margin_deg, rel=1e-6)
        assert wgc == pytest.approx(m.gain_crossover_rad_s, rel=1e-6)
        if not sampled:  # a continuous delay margin is PM / w_c (one crossover here)
            assert np.radians(pm) / wgc == pytest.approx(m.delay_margin_s, rel=1e-6)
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
    # the yaw loop at u1 with everything else closed (margins of about -30 dB and 139 ms)
    m1 = analysis.cascade.loops[0].margins
    assert m1.gain_margin_lower_db == pytest.approx(-30.28, abs=0.01)
    assert m1.delay_margin_s == pytest.approx(0.1395, abs=1e-4)
    # the cascade: closing both broken inputs gives the Jacobian's eigenvalues
    A, B, C, D, dt, states, inputs, outputs, _, extra = loaded["cascade"]
    assert inputs == ["u1", "u2"] and outputs == ["y_u1", "y_u2"] and dt == 0 and extra["feedback_sign"] == -1
    cl = control.feedback(control.ss(A, B, C, D), np.eye(2))
    np.testing.assert_allclose(
        np.sort_complex(cl.poles()), np.sort_complex(analysis.cascade.eigenvalues), rtol=1e-7, atol=1e-6
    )
    # the closed cascade is the exact Jacobian: its along-track mode exactly zero, and flagged
    A, B, *_, extra = loaded["cascade_closed"]
    np.testing.assert_allclose(np.asarray(A), np.asarray(analysis.cascade.jacobian), rtol=0, atol=0)
    assert extra["feedback_sign"] == 0 and extra["marginal"] == [[0.0, 0.0]]
    assert np.max(control.ss(A, B, np.eye(7), 0).poles().real) == 0.0  # marginal: not < 0 (Octave isstable 0)
    # the plant and the controller, connected by u = controller(plant outputs), are the closed cascade
    P = control.ss(*loaded["plant"][:4])
    Kc = control.ss(*loaded["controller"][:4])
    closed = control.feedback(P, Kc, sign=+1)
    np.testing.assert_allclose(
        np.sort_complex(closed.poles()), np.sort_complex(analysis.cascade.eigenvalues), rtol=1e-9, atol=1e-9
    )
    # the sampled cascade as one discrete system: closed, it has every pole of the SISO loops' closed
    # loop and, at z = 1, the along-track error and the true cross-track error the law never sees
    # (the paper's law; odometry), flagged as marginal
    A, B, C, D, dt, states, *_, extra = loaded["cascade_sampled"]
    assert dt == TS and extra["delay"] == DELAY
    assert states[:7] == ["e_along", "e_cross", "e_theta", "alpha", "alpha_dot", "e_v", "theta_dot"]
    poles = control.feedback(control.ss(A, B, C, D, dt), np.eye(2)).poles()
    for z in analysis.cascade_sampled[0].poles:
        assert np.min(np.abs(poles - z)) < 1e-7
    assert sum(abs(z - 1.0) < 1e-9 for z in poles) == len(extra["marginal"]) >= 1


def test_closed_inner_loops_follow_their_references(systems):
    """tilt_closed: v_d -> v has unit DC gain (the loop is of type 1 in v_d); yaw_closed:
    theta'_d -> theta' too, and the fed-forward theta''_d -> theta' is 1 / (s + k)."""
    t = an.as_statespace(systems["tilt_closed"])
    assert t.input_labels == ["v_d"] and t.output_labels == ["alpha", "alpha_dot", "v", "u2"]
    dc = np.squeeze(control.dcgain(t))
    assert dc[2] == pytest.approx(1.0, rel=1e-12) and abs(dc[0]) < 1e-12 and abs(dc[3]) < 1e-9
    y = an.as_statespace(systems["yaw_closed"])
    assert complex(control.evalfr(y, 0.0)[0, 0]) == pytest.approx(1.0)
    k = -float(systems["yaw_closed"].A[0, 0])
    assert complex(control.evalfr(y, 3j)[0, 1]) == pytest.approx(1.0 / (3j + k))


def test_python_api_returns_named_statespaces(analysis):
    ss = an.statespaces(analysis)
    tilt = ss["tilt"]
    assert isinstance(tilt, control.StateSpace)
    assert tilt.state_labels == ["alpha", "alpha_dot", "v"]
    assert tilt.input_labels == ["u2"] and tilt.output_labels == ["y_u2"]
    assert ss["tilt_sampled"].dt == TS and ss["tilt_sampled"].state_labels[-1] == "u2[k-1]"
    assert ss["yaw_inner"].input_labels == ["w"] and ss["loop_u1"].input_labels == ["u1"]
    # the inner yaw loop is k/s (eq. 29 after the linearisation of eq. 27)
    k = analysis.yaw_k
    assert complex(np.squeeze(control.evalfr(ss["yaw_inner"], 2j))) == pytest.approx(k / 2j)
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
    assert f"exported {len(ALL)} systems" in res.stderr
    json.loads(res.stdout)  # stdout stays one JSON object
    assert set(_read(f)) == ALL
    # no sample time: no sampled loops
    g = tmp_path / "c.json"
    assert runner.invoke(app, ["analyze", "--export", str(g)]).exit_code == 0
    assert set(json.loads(g.read_text())["systems"]) == {n for n in ALL if not n.endswith("sampled")}
    folder = tmp_path / "dir.json"
    folder.mkdir()
    for bad, needle in ((tmp_path / "x.txt", "unknown format '.txt'"), (folder, "is a folder")):
        res = runner.invoke(app, ["analyze", "--export", str(bad)])
        assert res.exit_code == 2 and needle in res.stderr and res.stderr.count("\n") == 1
