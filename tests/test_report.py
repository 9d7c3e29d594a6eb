"""``balbot report``: sections, numbers against the JSON commands, figures, offline, packaging.

The numbers in the HTML are compared with the JSON outputs of ``balbot design``,
``analyze`` and ``simulate`` through the report's own formatting rule
(:func:`balbot_cli.present.report.fmt_num`, 4 significant digits); every table cell that shows
a figure names it in a ``data-k`` attribute.
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import struct
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from html.parser import HTMLParser
from pathlib import Path

import pytest
from independent import example_tilt_margins, example_toml, yaw_margins
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.present.report import TEMPLATE_NAMES, fmt_complex, fmt_num

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "robot.toml"
EPOCH = "1700000000"
EPOCH_ISO = "2023-11-14T22:13:20Z"
SECTIONS = ["verdict", "robot", "design", "analysis", "simulations", "provenance"]
SVG_NS = "http://www.w3.org/2000/svg"
NAMESPACE_URLS = {SVG_NS, "http://www.w3.org/1999/xlink"}
runner = CliRunner()


# --------------------------------------------------------------------------- helpers


class Page(HTMLParser):
    """What the tests read from a report: data-k cells, sections, links, images."""

    def __init__(self, html: str):
        super().__init__(convert_charrefs=True)
        self.cells: dict[str, str] = {}
        self.sections: list[str] = []
        self.nav: list[str] = []
        self.urls: list[tuple[str, str, str]] = []  # (tag, attribute, value)
        self.imgs: list[dict[str, str]] = []
        self.tags: list[str] = []
        self._open: list[tuple[str, list[str]]] = []
        self._in_nav = False
        self.feed(html)

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append(tag)
        for name in ("src", "href", "xlink:href", "action", "poster", "srcset"):
            if name in a:
                self.urls.append((tag, name, a[name] or ""))
        if tag == "section":
            self.sections.append(a.get("id", ""))
        if tag == "nav":
            self._in_nav = True
        if tag == "a" and self._in_nav:
            self.nav.append(a.get("href", ""))
        if tag == "img":
            self.imgs.append(a)
        if "data-k" in a:
            self._open.append((a["data-k"], []))

    def handle_endtag(self, tag):
        if tag == "nav":
            self._in_nav = False
        if tag in ("td", "th") and self._open:
            key, parts = self._open.pop()
            assert key not in self.cells, f"data-k {key} appears twice"
            self.cells[key] = "".join(parts).strip()

    def handle_data(self, data):
        if self._open:
            self._open[-1][1].append(data)


def _fmt_list(pairs) -> str:
    return ", ".join(fmt_complex(p) for p in pairs) or "none"


def _fast_config(
    tmp: Path, name: str = "fast.toml", poles: str = "[-4.0, -6.0, -8.0]", engine: str | None = None, **requirements
) -> Path:
    """The example robot with one 4 s scenario (fast to run), optionally other poles/limits
    and a pinned ``[simulation] engine``."""
    import tomlkit

    doc = tomlkit.parse(EXAMPLE.read_text(encoding="utf-8"))
    doc["controller"]["inner"]["poles"] = tomlkit.parse(f"p = {poles}")["p"]
    del doc["scenarios"]["line"]
    doc["scenarios"]["circle"]["duration"] = 4.0
    if engine is not None:
        doc["simulation"]["engine"] = engine
    for key, value in requirements.items():
        doc["requirements"][key] = value
    path = tmp / name
    path.write_text(tomlkit.dumps(doc), encoding="utf-8")
    return path


def _one_line_error(res, *needles: str) -> None:
    assert res.exit_code == 2, (res.exit_code, res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("balbot: error: "), res.stderr
    for n in needles:
        assert n in lines[0], lines[0]
    assert res.stdout == ""


@pytest.fixture
def no_figures(monkeypatch):
    """Skip drawing the figures (the tests that use it are about something else)."""
    monkeypatch.setattr("balbot_cli.present.report.render_figures", lambda result, fmt="svg", workers=None: {})


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def default_report(tmp_path_factory):
    """The report of the built-in default robot, through the CLI layer's writer."""
    from balbot_cli.cli.reporting import write_report_for
    from balbot_cli.config import load_config
    from balbot_cli.gate.verdict import verdict
    from balbot_cli.pipeline import run_pipeline, summarize

    out = tmp_path_factory.mktemp("report") / "report.html"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SOURCE_DATE_EPOCH", EPOCH)
        result = run_pipeline(load_config(None))
        rep = write_report_for(result, verdict(result, show_robustness=True), out)
    html = out.read_text(encoding="utf-8")
    return {"result": result, "summary": summarize(result), "html": html, "page": Page(html), "path": out,
            "checks": rep.checks}  # fmt: skip


@pytest.fixture(scope="module")
def cli_json():
    """The JSON outputs the report's tables must agree with."""
    out = {}
    for name, args in (
        ("design", ["design", "--json"]),
        ("analyze", ["analyze", "--json"]),
        ("circle", ["simulate", "circle", "--json"]),
        ("line", ["simulate", "line", "--json"]),
    ):
        res = runner.invoke(app, args)
        assert res.exit_code == 0, res.stderr
        out[name] = json.loads(res.stdout)
    return out


# --------------------------------------------------------------------------- structure


@pytest.mark.slow
def test_every_section_in_order(default_report):
    page, html = default_report["page"], default_report["html"]
    assert page.sections == SECTIONS  # no "changes" without a baseline
    assert page.nav == [f"#{s}" for s in SECTIONS]
    for i, title in enumerate(("Verdict", "Robot", "Design", "Analysis", "Simulations", "Provenance"), start=1):
        assert re.search(rf"<h2 id=\"{SECTIONS[i - 1]}-h\">{i}\. {title}", html), title
    assert html.index('id="verdict"') < html.index('id="robot"')  # the verdict is at the top
    assert html.startswith("<!DOCTYPE html>") and '<html lang="en">' in html
    for heading in ("Coefficients of eq. (33)", "Gains, eq. (32)", "Time-scale separation", "Stability margins",
                    "Root loci", "Linearised cascade", "Scenario circle", "Scenario line"):  # fmt: skip
        assert heading in html


def test_verdict_lists_every_requirement(default_report):
    from balbot_cli.gate.verdict import verdict

    cfg = default_report["result"].config
    checks = verdict(default_report["result"]).checks
    # counted from the config: per loop its stability and the 7 margin limits it sets (GM up
    # and down, PM, delay, disk, |S|, |T|); max_pole_real; per scenario stays_upright + its 4 limits
    req = cfg.requirements
    n_loop = 1 + sum(
        2 if v is not None and k in ("min_gain_margin_db", "max_sensitivity_db") else int(v is not None)
        for k, v in (
            ("min_gain_margin_db", req.get("min_gain_margin_db")),
            ("min_phase_margin_deg", req.get("min_phase_margin_deg")),
            ("min_delay_margin_s", req.get("min_delay_margin_s")),
            ("min_disk_margin", req.get("min_disk_margin")),
            ("max_sensitivity_db", req.get("max_sensitivity_db")),
        )
    )
    n_scen = sum(1 + len(s.limits.values) for s in cfg.scenarios)
    n = 2 * n_loop + int(req.get("max_pole_real") is not None) + int(req.get("min_time_scale_separation") is not None)
    n += n_scen
    assert len(checks) == n and checks == default_report["checks"]
    cells, html = default_report["page"].cells, default_report["html"]
    for i, c in enumerate(checks):
        assert cells[f"check.{i}.value"] == fmt_num(c.value)
        assert cells[f"check.{i}.limit"] == fmt_num(c.limit)
        assert f'<th scope="row" class="name line1">{c.name}</th>' in html.replace("&#39;", "'")
    assert html.count('<span class="badge pass">pass</span>') == n
    assert f"PASS: all {n} requirements hold" in html


def test_robot_parameters_with_units(default_report):
    cells = default_report["page"].cells
    robot = default_report["result"].config.robot
    for name in ("m0", "mw", "Jx", "Jy", "Jz", "l", "r", "b", "g"):
        assert cells[f"robot.{name}"] == fmt_num(getattr(robot, name))
    assert cells["robot.tau_max"] == "unlimited"
    html = default_report["html"]
    assert "mass of the main body" in html and "kg m\u00b2" in html and "wheel radius" in html


# --------------------------------------------------------------------------- numbers vs JSON


def test_design_matches_design_json(default_report, cli_json):
    cells, d = default_report["page"].cells, cli_json["design"]
    for k in ("k10", "k11", "k20", "yaw_pole"):
        assert cells[f"design.{k}"] == fmt_num(d[k]), k
    for k in ("c0", "c1", "c2", "c3", "d1"):
        assert cells[f"design.coefficients.{k}"] == fmt_num(d["coefficients"][k]), k
    for i, pole in enumerate(d["poles"]):
        assert cells[f"design.poles.{i}"] == fmt_complex(pole)
        assert cells[f"design.wn.{i}"] == fmt_num(d["wn"][i])
        assert cells[f"design.zeta.{i}"] == fmt_num(d["zeta"][i])
    for k in ("inner_rate", "outer_rate", "ratio"):
        assert cells[f"design.separation.{k}"] == fmt_num(d["separation"][k]), k
    assert f"ratio (wanted &ge; {fmt_num(d['separation']['required'])})" in default_report["html"]
    assert cells["design.yaw_k"] == "8"
    assert [cells[f"design.outer.{k}"] for k in ("a1", "a2", "a3", "d0")] == ["0.5", "1", "2", "1"]
    assert "too small" in default_report["html"]  # the example's separation is 2x < 3x


_MARGIN_KEYS = ("gain_margin_db", "gain_margin_lower_db", "phase_margin_deg", "disk_margin", "disk_gain_margin_db",
                "disk_phase_margin_deg", "peak_sensitivity_db", "peak_complementary_db")  # fmt: skip
_CROSSOVERS = {"phase_crossover_rad_s": "gain_margin_db", "phase_crossover_lower_rad_s": "gain_margin_lower_db",
               "gain_crossover_rad_s": "phase_margin_deg"}  # fmt: skip


def _check_loop(cells: dict, key: str, loop: dict) -> None:
    assert cells[f"{key}.stable"] == "stable"
    for k in _MARGIN_KEYS:  # analyze's JSON: "inf"/"-inf" infinite (float() reads them), null none
        assert cells[f"{key}.{k}"] == fmt_num(None if loop[k] is None else float(loop[k])), (key, k)
    for k, margin in _CROSSOVERS.items():
        infinite = loop[margin] is None or isinstance(loop[margin], str)
        assert cells[f"{key}.{k}"] == ("\u2013" if infinite else fmt_num(loop[k])), (key, k)
    dm = loop["delay_margin_s"]
    assert cells[f"{key}.delay_margin_ms"] == fmt_num(None if dm is None else 1e3 * float(dm))
    assert cells[f"{key}.encirclements"] == f"{loop['encirclements']} / {loop['open_loop_unstable_poles']}"
    assert cells[f"{key}.poles"] == _fmt_list(loop["poles"])


def test_analysis_matches_analyze_json(default_report, cli_json):
    cells, a = default_report["page"].cells, cli_json["analyze"]
    _check_loop(cells, "tilt_loop", a["tilt_loop"])
    _check_loop(cells, "yaw_loop", a["yaw_loop"])
    for where in ("u1", "u2"):
        _check_loop(cells, f"cascade_{where}", a["cascade"]["loops"][where])
    # the numbers themselves from python-control and the closed form of k / s, as the report rounds them
    _, yaw_dm = yaw_margins(example_toml()["controller"]["yaw"]["k"])
    assert cells["tilt_loop.phase_margin_deg"] == fmt_num(example_tilt_margins().phase_margin_deg)
    assert cells["yaw_loop.delay_margin_ms"] == fmt_num(1e3 * yaw_dm)
    assert example_tilt_margins().gain_margin_db is None
    assert cells["tilt_loop.gain_margin_db"] == "\u221e"  # no upper gain margin: shown as infinity
    c = a["cascade"]
    assert cells["cascade.eigenvalues"] == _fmt_list(c["poles"])
    assert cells["cascade.inner_poles"] == _fmt_list(c["inner_poles"])
    assert cells["cascade.outer_poles"] == _fmt_list(c["outer_poles"])
    assert cells["cascade.marginal"] == _fmt_list(c["marginal_poles"])
    assert cells["cascade.separation"] == fmt_num(c["time_scale_separation"])
    loci = {"tilt": a["tilt_loop"]["root_loci"]["kappa"], "yaw": a["yaw_loop"]["root_loci"]["k"],
            **{k: a["tilt_loop"]["root_loci"][k] for k in ("k10", "k11", "k20")}}  # fmt: skip
    for name, rl in loci.items():
        assert cells[f"locus.{name}.lower"] == fmt_num(rl["stable_kappa_lower"], none="0"), name
        assert cells[f"locus.{name}.upper"] == fmt_num(rl["stable_kappa_upper"]), name
        assert cells[f"locus.{name}.nominal"] == fmt_num(rl["nominal_gain"]), name


@pytest.mark.parametrize("scenario", ["circle", "line"])
def test_metrics_match_simulate_json(default_report, cli_json, scenario):
    cells, m = default_report["page"].cells, cli_json[scenario]
    for k in ("max_tilt_deg", "rms_error", "final_error", "peak_torque", "min_v", "saturated_time", "switches"):
        assert cells[f"scenario.{scenario}.{k}"] == fmt_num(m[k]), k
    assert cells[f"scenario.{scenario}.settling_time"] == fmt_num(m["settling_time"], none="never")
    assert cells[f"scenario.{scenario}.fell"] == "no"
    assert cells[f"scenario.{scenario}.duration"] == "20"
    assert m["status"] == "ok" and f'Scenario {scenario} <span class="badge pass">ok</span>' in default_report["html"]


def test_the_one_formatting_rule():
    assert fmt_num(-17.550089552238806) == "-17.55"
    assert fmt_num(-3.9999999999999862) == "-4"
    assert fmt_num(0.06360879089344486) == "0.06361"
    assert fmt_num(-0.0) == "0" and fmt_num(None) == "\u221e" and fmt_num(None, none="never") == "never"
    assert fmt_num(6) == "6" and fmt_num(5942) == "5942" and fmt_num(True) == "yes"
    assert fmt_num(float("inf")) == "\u221e" and fmt_num(-3.18e-7) == "-3.18e-07"
    assert fmt_complex(complex(-3, 1)) == "-3+1j" and fmt_complex([-3.0, -1.0]) == "-3-1j"
    assert fmt_complex([-4.0, 1e-15]) == "-4"


# --------------------------------------------------------------------------- figures and offline


def test_every_figure_decodes(default_report):
    html = default_report["html"]
    svgs = re.findall(r"<svg\b.*?</svg>", html, flags=re.S)
    assert len(svgs) == 6 + 4 * 2  # root loci, Bode, Nyquist of both loops; four per scenario (with the torques)
    ids: list[str] = []
    refs: set[str] = set()
    for text in svgs:
        root = ET.fromstring(text)
        assert root.tag == f"{{{SVG_NS}}}svg"
        w, h = (float(root.get(k).removesuffix("pt")) for k in ("width", "height"))
        assert w > 100 and h > 100 and root.get("viewBox")
        assert root.get("role") == "img"
        title = root.find(f"{{{SVG_NS}}}title")
        assert title is not None and title.get("id") == root.get("aria-labelledby") and title.text
        assert root.find(f"{{{SVG_NS}}}metadata") is None
        assert len(list(root.iter(f"{{{SVG_NS}}}path"))) > 20  # really drawn
        ids += [el.get("id") for el in root.iter() if el.get("id")]
        refs |= set(re.findall(r'href="#([^"]+)"', text)) | set(re.findall(r"url\(#([^)]+)\)", text))
    all_ids = re.findall(r'\bid="([^"]+)"', html)
    assert len(all_ids) == len(set(all_ids)), "ids must be unique in the page (inline SVGs are prefixed)"
    assert refs <= set(ids), f"dangling references: {sorted(refs - set(ids))[:5]}"
    for img in Page(html).imgs:  # PNG figures, if any, are data URIs
        _check_png_data_uri(img)


def _check_png_data_uri(img: dict) -> None:
    src = img["src"]
    assert src.startswith("data:image/png;base64,") and img.get("alt")
    data = base64.b64decode(src.split(",", 1)[1], validate=True)
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    w, h = struct.unpack(">II", data[16:24])
    assert w > 100 and h > 100


def test_png_embedding_decodes():
    from matplotlib.figure import Figure

    from balbot_cli.present.report import embed_figure

    fig = Figure(figsize=(3, 2))
    fig.subplots().plot([0, 1], [1, 0])
    markup = embed_figure(fig, "png", prefix="f1-", title='a "line" <plot>')
    page = Page(markup)
    assert len(page.imgs) == 1 and page.imgs[0]["alt"] == 'a "line" <plot>'
    _check_png_data_uri(page.imgs[0])
    assert embed_figure(fig, "png", prefix="f1-", title="x") == embed_figure(fig, "png", prefix="f1-", title="x")
    svg = embed_figure(fig, "svg", prefix="f9-", title="t")
    assert ET.fromstring(svg).get("aria-labelledby") == "f9-title"
    with pytest.raises(ValueError):
        embed_figure(fig, "pdf", prefix="x", title="x")


def test_no_external_request(default_report):
    html = default_report["html"]
    page = default_report["page"]
    for tag, attr, value in page.urls:
        assert value.startswith(("#", "data:")), (tag, attr, value[:80])
        if not value.startswith("data:"):
            assert "//" not in value, (tag, attr, value)
    for value in re.findall(r"url\(\s*['\"]?([^'\")]*)", html):
        assert value.startswith(("#", "data:")), value
    without_data = re.sub(r"data:[^\"')\s]*", "", html)  # base64 may contain "//"
    for url in re.findall(r"(?:https?:)?//[^\s\"'<>)]*", without_data):
        base = url.rstrip("/")
        assert base in NAMESPACE_URLS, f"external URL in the report: {url}"
    assert not {"script", "link", "iframe", "object", "embed", "base", "video", "audio"} & set(page.tags)
    assert "@import" not in html and "@font-face" not in html
    assert "default-src 'none'" in html  # the page forbids itself any request


def test_css_inlined_responsive_printable(default_report):
    html = default_report["html"]
    styles = re.findall(r"<style>(.*?)</style>", html, flags=re.S)
    assert len(styles) == 1
    css = styles[0]
    assert "@media print" in css and "@media (max-width: 40rem)" in css
    assert re.search(r"\.table-wrap\s*\{[^}]*overflow-x:\s*auto", css)
    assert re.search(r"\.fig svg, \.fig img \{[^}]*max-width: 100%", css)
    assert '<meta name="viewport" content="width=device-width, initial-scale=1">' in html
    assert html.count('<div class="table-wrap"') == html.count("<table")


def test_accessibility_basics(default_report):
    html = default_report["html"]
    page = default_report["page"]
    assert all(img.get("alt") for img in page.imgs)
    assert html.count("<figure") == html.count("<figcaption>") == 14
    tables = re.findall(r"<table.*?</table>", html, flags=re.S)
    assert tables and all("<th" in t for t in tables)
    for section in SECTIONS:
        assert f'aria-labelledby="{section}-h"' in html


def test_provenance(default_report):
    import hashlib

    import numpy

    html = default_report["html"]
    text = default_report["result"].config.text
    assert hashlib.sha256(text.encode()).hexdigest() in html
    assert f"{EPOCH_ISO} (SOURCE_DATE_EPOCH)" in html
    assert "&lt;built-in default&gt; (identical to examples/robot.toml)" in html
    for lib in ("numpy", "scipy", "control", "matplotlib", "jinja2"):
        assert f'<th scope="row">{lib}</th>' in html
    assert f'<td class="mono wrap-text">{numpy.__version__}</td>' in html
    assert '<th scope="row">git commit</th><td class="mono wrap-text">none</td>' in html
    assert f'<th scope="row">python</th><td class="mono wrap-text">{sys.version.split()[0]}' in html


# --------------------------------------------------------------------------- the command


@pytest.mark.slow
def test_default_run_writes_balbot_report_html_byte_identical(default_report, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = runner.invoke(app, ["report"], env={"SOURCE_DATE_EPOCH": EPOCH})
    assert res.exit_code == 0, res.stderr
    n = len(default_report["checks"])
    assert res.stdout.splitlines() == ["balbot-report.html", f"verdict: PASS ({n} requirements hold)"]
    assert res.stderr == ""  # no terminal: no progress
    written = tmp_path / "balbot-report.html"
    assert written.read_bytes() == default_report["path"].read_bytes()  # same input, same bytes
    assert [p.name for p in tmp_path.iterdir()] == ["balbot-report.html"]


def test_report_time(monkeypatch):
    from datetime import UTC, datetime

    from balbot_cli.cli.reporting import report_time
    from balbot_cli.errors import ConfigError

    assert report_time({"SOURCE_DATE_EPOCH": EPOCH}) == (datetime(2023, 11, 14, 22, 13, 20, tzinfo=UTC),
                                                         "SOURCE_DATE_EPOCH")  # fmt: skip
    now, source = report_time({})
    assert source == "clock" and abs((datetime.now(UTC) - now).total_seconds()) < 5
    for bad in ("yesterday", "-5", "1.5", "9" * 30):
        with pytest.raises(ConfigError, match="SOURCE_DATE_EPOCH"):
            report_time({"SOURCE_DATE_EPOCH": bad})


def test_bad_source_date_epoch_is_a_usage_error(tmp_path):
    out = tmp_path / "r.html"
    res = runner.invoke(app, ["report", "--out", str(out)], env={"SOURCE_DATE_EPOCH": "soon"})
    _one_line_error(res, "SOURCE_DATE_EPOCH")
    assert not out.exists()


def test_git_commit_of_the_config_folder(tmp_path, monkeypatch):
    from balbot_cli.cli.reporting import git_commit

    sha = "0123456789abcdef0123456789abcdef01234567"
    cfg_dir = tmp_path / "proj"
    cfg_dir.mkdir()
    fake = tmp_path / "bin"
    fake.mkdir()
    (fake / "git").write_text(
        f'#!/bin/sh\n[ "$1 $2" = "rev-parse HEAD" ] && [ "$(pwd)" = "{cfg_dir}" ] && echo {sha} && exit 0\n'
        "echo 'fatal: not a git repository' >&2; exit 128\n"
    )
    (fake / "git").chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake}{os.pathsep}{os.environ['PATH']}")
    assert git_commit(str(cfg_dir / "robot.toml")) == sha
    assert git_commit(str(tmp_path / "robot.toml")) is None  # git fails: no commit
    assert git_commit("<built-in default>") is None
    monkeypatch.setenv("PATH", str(tmp_path / "nowhere"))
    assert git_commit(str(cfg_dir / "robot.toml")) is None  # no git at all


@pytest.mark.slow
def test_failing_requirements_still_exit_0_with_toml_baseline(tmp_path, monkeypatch, no_figures):
    cfg = _fast_config(tmp_path, min_phase_margin_deg=80.0)
    base = _fast_config(tmp_path, "old.toml", poles='["-3+1j", "-3-1j", -7.0]')
    out = tmp_path / "sub" / "r.html"
    from balbot_cli.cli import common

    monkeypatch.setattr(common, "is_tty", lambda: True)
    stages: list[str] = []
    shown = common.StageProgress.stage
    monkeypatch.setattr(common.StageProgress, "stage", lambda self, name: (stages.append(name), shown(self, name)))
    from balbot_cli.gate import verdict

    diffs, real_diff = [], verdict.summary_diff  # the changes the verdict computes (not both pipelines again here)

    def spy(baseline, summary):
        diffs.append(real_diff(baseline, summary))
        return diffs[-1]

    monkeypatch.setattr(verdict, "summary_diff", spy)
    res = runner.invoke(
        app, ["report", "--config", str(cfg), "--out", str(out), "--baseline", str(base)],
        env={"SOURCE_DATE_EPOCH": EPOCH},
    )  # fmt: skip
    assert res.exit_code == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines[0] == str(out) and len(lines) == 2
    assert lines[1].startswith("verdict: FAIL (") and "tilt_loop: min_phase_margin_deg" in lines[1]
    assert "report: " in res.stderr  # the progress bar (on stderr only)
    assert stages == ["baseline design", "baseline analysis", "baseline scenario circle",
                      "design", "analysis", "scenario circle", "rendering"]  # fmt: skip
    html = out.read_text(encoding="utf-8")
    page = Page(html)
    assert page.sections == [*SECTIONS[:-1], "changes", "provenance"]
    assert '<p class="verdict fail" role="status">FAIL:' in html
    assert "max_phase_margin_loss_deg" in html  # regression requirements come with a baseline
    old = json.loads(runner.invoke(app, ["design", "--json", "--config", str(base)]).stdout)
    new = json.loads(runner.invoke(app, ["design", "--json", "--config", str(cfg)]).stdout)
    (changes,) = diffs
    assert any(ch.group == "gains" for ch in changes) and any(ch.group == "poles" for ch in changes)
    for i, ch in enumerate(changes):
        if ch.group == "gains" and ch.name in ("k10", "k11", "k20"):
            assert page.cells[f"change.{i}.old"] == fmt_num(old[ch.name])
            assert page.cells[f"change.{i}.new"] == fmt_num(new[ch.name])
        if ch.group == "poles":
            assert page.cells[f"change.{i}.old"] == ch.old and page.cells[f"change.{i}.new"] == ch.new
    assert "k10</th>" in html and "-3+1j" in html and "&rarr;" in html
    figures = [ch for ch in changes if ch.group != "config"]  # the settings are counted apart (19.6)
    assert f"of {len(figures)} compared figures changed" in html


@pytest.mark.slow
def test_json_baseline_both_forms(tmp_path, no_figures):
    from balbot_cli.gate.baseline import load_baseline

    cfg = _fast_config(tmp_path)
    summary = load_baseline(cfg)
    assert summary.format == "balbot-result/1"
    check_out = tmp_path / "check.json"
    check_out.write_text(json.dumps({"format": "balbot-check/1", "verdict": "pass", "summary": summary.to_json()}))
    bare = tmp_path / "summary.json"
    bare.write_text(json.dumps(summary.to_json()))
    assert load_baseline(check_out) == load_baseline(bare) == summary  # the JSON round trip is exact
    noext = tmp_path / "saved-result"
    noext.write_text(json.dumps(summary.to_json()))
    assert load_baseline(noext) == load_baseline(bare)  # told apart by content
    out = tmp_path / "r.html"
    res = runner.invoke(app, ["report", "--config", str(cfg), "--baseline", str(check_out), "--out", str(out)])
    assert res.exit_code == 0, res.stderr
    html = out.read_text(encoding="utf-8")
    assert "0 of " in html and "compared figures changed" in html  # same config: nothing changed
    assert f'<th scope="row">baseline</th><td class="mono wrap-text">{check_out}</td>' in html


@pytest.mark.parametrize(
    ("name", "content", "needle"),
    [
        ("missing.json", None, "no such file"),
        ("bad.json", "{not json", "not valid JSON"),
        ("list.json", "[1, 2]", "expected a JSON object"),
        ("untagged.json", '{"design": {}}', 'no "format": "balbot-result/1" tag'),
        ("other.json", '{"format": "balbot-result/9"}', "is not supported"),
        ("check.json", '{"format": "balbot-check/1", "summary": 3}', "summary: expected an object"),
        ("nan.json", '{"format": "balbot-result/1", "x": NaN}', "not valid JSON"),
        ("nodesign.json", '{"format": "balbot-result/1"}', "design: missing"),
        ("badgain.json", '{"format": "balbot-result/1", "design": {"k10": "x"}}', "design.k10"),
        ("bad.toml", "[robot\nm0 = 1", "not valid TOML"),
        ("invalid.toml", "[robot]\nm0 = -1\n", "robot"),
    ],
)
def test_bad_baseline_is_one_line_exit_2(tmp_path, name, content, needle):
    base = tmp_path / name
    if content is not None:
        base.write_text(content)
    out = tmp_path / "r.html"
    res = runner.invoke(app, ["report", "--baseline", str(base), "--out", str(out)])
    _one_line_error(res, f"baseline {base}", needle)
    assert not out.exists()


def test_baseline_folder_and_incomplete_summary(tmp_path, no_figures):
    from balbot_cli.errors import ConfigError
    from balbot_cli.gate.baseline import load_baseline

    res = runner.invoke(app, ["report", "--baseline", str(tmp_path), "--out", str(tmp_path / "r.html")])
    _one_line_error(res, "is a folder")
    summary = load_baseline(_fast_config(tmp_path)).to_json()
    for path, value, needle in (
        (("design", "poles"), [[1.0]], "design.poles"),
        (("tilt_loop",), None, "tilt_loop: missing"),
        (("yaw_loop", "phase_margin_deg"), "90", "yaw_loop.phase_margin_deg"),
        (("scenarios", "circle", "max_tilt_deg"), None, "scenarios.circle.max_tilt_deg"),
    ):
        broken = json.loads(json.dumps(summary))
        node = broken
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
        f = tmp_path / "b.json"
        f.write_text(json.dumps({"summary": broken}))
        with pytest.raises(ConfigError, match=re.escape(needle)):
            load_baseline(f)


def test_out_is_checked_first(tmp_path):
    res = runner.invoke(app, ["report", "--out", str(tmp_path)])
    _one_line_error(res, "is a folder")
    res = runner.invoke(app, ["report", "--config", str(tmp_path / "none.toml"), "--out", str(tmp_path / "r.html")])
    _one_line_error(res, "no such file")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_a_failure_never_leaves_a_half_written_file(tmp_path, monkeypatch, no_figures):
    cfg = _fast_config(tmp_path)
    out = tmp_path / "r.html"
    out.write_text("the previous report")
    from balbot_cli import pipeline

    results, real_run = [], pipeline.run_pipeline  # both runs are of the same config: compute it once

    def run_once(config, **kwargs):
        if not results:
            results.append(real_run(config, **kwargs))
        return results[0]

    monkeypatch.setattr(pipeline, "run_pipeline", run_once)

    def boom(*args, **kwargs):
        raise OSError(28, "No space left on device")

    real_replace = os.replace
    monkeypatch.setattr(os, "replace", boom)
    res = runner.invoke(app, ["report", "--config", str(cfg), "--out", str(out)])
    monkeypatch.setattr(os, "replace", real_replace)
    _one_line_error(res, str(out), "cannot write", "No space left")
    assert out.read_text() == "the previous report"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fast.toml", "r.html"]  # no temporary file left

    from balbot_cli.present.report import ReportError

    def broken_template(*args, **kwargs):
        raise ReportError("cannot render the report: boom")

    monkeypatch.setattr("balbot_cli.present.report.render_html", broken_template)
    res = runner.invoke(app, ["report", "--config", str(cfg), "--out", str(out)])
    _one_line_error(res, "cannot render the report")
    assert out.read_text() == "the previous report"


def test_help_says_exit_0_and_stays_light():
    res = runner.invoke(app, ["report", "--help"])
    assert res.exit_code == 0
    flat = " ".join(res.stdout.split())
    assert "--config" in flat and "--out" in flat and "--baseline" in flat
    assert "Exit code: 0 whenever the report was written, also when requirements fail" in flat
    assert "SOURCE_DATE_EPOCH" in flat
    code = (
        "import sys; import balbot_cli.cli.commands.report; "
        "print(sorted(m for m in ('control', 'matplotlib', 'scipy', 'jinja2', 'numpy') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"  # heavy modules are imported inside the command


@pytest.mark.slow
def test_unstable_design_and_fallen_robot_are_shown(tmp_path, no_figures):
    import tomlkit

    cfg = _fast_config(tmp_path)
    doc = tomlkit.parse(cfg.read_text())
    doc["controller"]["inner"] = tomlkit.parse("k10 = 17.0\nk11 = -2.9\nk20 = -2.85\n")
    cfg.write_text(tomlkit.dumps(doc))
    out = tmp_path / "r.html"
    res = runner.invoke(app, ["report", "--config", str(cfg), "--out", str(out)])
    assert res.exit_code == 0, res.stderr  # written: exit 0 even though nothing holds
    assert "tilt_loop: closed_loop_stable" in res.stdout and "scenario:circle: stays_upright" in res.stdout
    html = out.read_text(encoding="utf-8")
    cells = Page(html).cells
    assert cells["tilt_loop.stable"] == "UNSTABLE" and cells["yaw_loop.stable"] == "stable"
    assert cells["tilt_loop.phase_margin_deg"] == "\u2013"  # no margin of an unstable loop
    assert cells["locus.tilt.lower"] == cells["locus.tilt.upper"] == "\u2013"
    assert cells["scenario.circle.fell"].startswith("yes, at t = ")
    assert cells["scenario.circle.settling_time"] == "never"
    assert '<span class="badge fail">fell at t = ' in html
    assert "The tilt/velocity loop is unstable" in html


@pytest.mark.slow
def test_a_scenario_that_fails_its_requirements_is_not_badged_ok(tmp_path, no_figures):
    """The badge beside a scenario's heading says what the verdict says of it: a robot that
    stays up but breaks the scenario's limits is ``fails <requirements>``, not ``ok``."""
    cfg = _fast_config(tmp_path, max_tilt_deg=1.0, max_final_error=1e-6)
    out = tmp_path / "r.html"
    res = runner.invoke(app, ["report", "--config", str(cfg), "--out", str(out)])
    assert res.exit_code == 0, res.stderr
    assert "scenario:circle: max_tilt_deg" in res.stdout
    html = out.read_text(encoding="utf-8")
    assert 'Scenario circle <span class="badge fail">fails max_tilt_deg, max_final_error, ' in html
    assert 'Scenario circle <span class="badge pass">ok</span>' not in html


# --------------------------------------------------------------------------- packaging


@pytest.mark.slow
def test_templates_ship_in_the_wheel_and_load_installed(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    for name in ("balbot_cli", "reports"):
        shutil.copytree(ROOT / name, src / name, ignore=ignore)
    assert sorted(p.name for p in (ROOT / "reports" / "templates").iterdir()) == sorted(TEMPLATE_NAMES)
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-q", "-w", str(tmp_path / "dist")],
        check=True, capture_output=True, cwd=tmp_path,
    )  # fmt: skip
    (wheel,) = (tmp_path / "dist").glob("balbot-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert {f"balbot_cli/_templates/{n}" for n in TEMPLATE_NAMES} <= names
    assert {"balbot_cli/present/report.py", "balbot_cli/gate/baseline.py", "balbot_cli/cli/commands/report.py"} <= names
    assert "balbot_cli/py.typed" in names  # PEP 561: the type hints ship too
    site = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "-q", "--target", str(site), str(wheel)],
        check=True, capture_output=True,
    )  # fmt: skip
    # the engine pinned: with auto this test process (which has the compiled kernel loaded)
    # would take it, the fresh one scipy, and their runs differ in the 8th digit
    cfg = _fast_config(tmp_path, engine="scipy")
    script = (
        "import sys; import balbot_cli, balbot_cli.present.report as r; "
        "print(balbot_cli.__file__); print(r.template_dir()); "
        "from balbot_cli.cli import main; sys.argv = ['balbot'] + sys.argv[1:]; main()"
    )
    env = {**os.environ, "PYTHONPATH": str(site), "SOURCE_DATE_EPOCH": EPOCH}
    env.pop("CI", None)
    proc = subprocess.run(
        [sys.executable, "-c", script, "report", "--config", str(cfg), "--out", "installed.html"],
        cwd=tmp_path, env=env, capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    module, templates, path, verdict = proc.stdout.splitlines()
    assert Path(module).is_relative_to(site) and Path(templates) == site / "balbot_cli" / "_templates"
    assert path == "installed.html" and verdict.startswith("verdict: ")
    html = (tmp_path / "installed.html").read_text(encoding="utf-8")
    assert Page(html).sections == SECTIONS and html.count("<svg") == 6 + 4
    # another process, another copy of balbot, the same input: the same bytes
    res = runner.invoke(app, ["report", "--config", str(cfg), "--out", str(tmp_path / "local.html")],
                        env={"SOURCE_DATE_EPOCH": EPOCH})  # fmt: skip
    assert res.exit_code == 0, res.stderr
    assert (tmp_path / "local.html").read_bytes() == (tmp_path / "installed.html").read_bytes()


# --------------------------------------------------------------------------- what each run was


def _html_of(path: Path, tmp_path: Path, monkeypatch) -> str:
    from balbot_cli.present.render import FigureWorkers

    monkeypatch.setattr("balbot_cli.cli.commands.report.figure_workers", lambda: FigureWorkers([]))
    out = tmp_path / f"{path.stem}.html"
    res = runner.invoke(app, ["report", "--config", str(path), "--out", str(out)], env={"SOURCE_DATE_EPOCH": EPOCH})
    assert res.exit_code == 0, res.output
    return out.read_text(encoding="utf-8")


@pytest.mark.slow
def test_the_design_says_whether_the_acceleration_feedforward_is_on(tmp_path, monkeypatch, no_figures):
    plain = _fast_config(tmp_path)
    on = tmp_path / "ff.toml"
    on.write_text(
        plain.read_text(encoding="utf-8").replace("poles = [", "acceleration_feedforward = true\npoles = [", 1),
        encoding="utf-8",
    )
    assert "Acceleration feedforward: off (the paper&rsquo;s law)." in _html_of(plain, tmp_path, monkeypatch)
    assert "Acceleration feedforward: <strong>on</strong>" in _html_of(on, tmp_path, monkeypatch)


@pytest.mark.slow
@pytest.mark.parametrize(("engine", "shown"), [("scipy", "scipy solve_ivp DOP853"), ("compiled", "compiled engine")])
def test_each_scenario_says_which_engine_ran_it(tmp_path, monkeypatch, no_figures, engine, shown):
    html = _html_of(_fast_config(tmp_path, engine=engine), tmp_path, monkeypatch)
    section = html[html.index('<section id="simulations"') :]
    assert f"Run by {shown}" in section[: section.index("</section>")]


@pytest.mark.slow
def test_a_firmware_report_names_the_firmware_loop_and_the_ideal_loops_engine(tmp_path, monkeypatch, no_figures):
    import tomlkit

    doc = tomlkit.parse((ROOT / "examples" / "firmware.toml").read_text(encoding="utf-8"))
    del doc["scenarios"]["line"]
    doc["scenarios"]["circle"]["duration"] = 3.0
    doc["requirements"]["max_tilt_deg"] = 1.0  # the firmware run stays up but breaks it
    path = tmp_path / "fw.toml"
    path.write_text(tomlkit.dumps(doc), encoding="utf-8")
    html = _html_of(path, tmp_path, monkeypatch)
    assert re.search(r'id="firmware-1-h">Scenario circle <span class="badge fail">fails max_tilt_deg\b', html)
    assert "Run by the firmware loop (the sampled controller every 0.01 s)" in html
    assert "The ideal loop run by scipy solve_ivp DOP853" in html or "The ideal loop run by compiled engine" in html


@pytest.mark.slow
def test_the_sections_are_numbered_in_order_with_a_firmware_table_and_a_baseline(tmp_path, no_figures):
    """Every section heading carries its place in the report (the Changes section was
    numbered 6 whatever came before it, beside a '6. Firmware')."""
    import tomlkit

    doc = tomlkit.parse((ROOT / "examples" / "firmware.toml").read_text(encoding="utf-8"))
    del doc["scenarios"]["line"]
    doc["scenarios"]["circle"]["duration"] = 2.0
    path = tmp_path / "fw.toml"
    path.write_text(tomlkit.dumps(doc), encoding="utf-8")
    doc["controller"]["inner"]["poles"] = tomlkit.parse("p = [-4.0, -6.0, -9.0]")["p"]
    (tmp_path / "old.toml").write_text(tomlkit.dumps(doc), encoding="utf-8")
    out = tmp_path / "r.html"
    res = runner.invoke(
        app, ["report", "--config", str(path), "--out", str(out), "--baseline", str(tmp_path / "old.toml")]
    )
    assert res.exit_code == 0, res.output
    headings = re.findall(r'<h2 id="([a-z]+)-h">(\d+)\. ', out.read_text(encoding="utf-8"))
    assert [h for h, _ in headings] == [*SECTIONS[:-1], "firmware", "changes", "provenance"]
    assert [int(n) for _, n in headings] == list(range(1, len(headings) + 1))


@pytest.mark.slow
def test_the_histograms_of_a_firmware_sweep_show_its_sampled_loops(monkeypatch):
    """The loop panels of a [firmware] sweep are each sample's sampled loop (at its own delay), not the continuous."""
    from test_robust import _firmware_text

    from balbot_cli.analysis.batch_margins import FIELDS
    from balbot_cli.config import loads_config
    from balbot_cli.gate.verdict import robustness
    from balbot_cli.present import plots_robust
    from balbot_cli.present.report_robust import robustness_context

    unc = "\n[uncertainty]\nsamples = 5\nseed = 4\n[uncertainty.firmware]\ndelay = { uniform = [0.0, 0.03] }\n"
    cfg = loads_config(_firmware_text(duration=1.0) + unc, "fw.toml")
    judged = type("V", (), {"robustness": robustness(cfg, show=True), "checks": ()})()
    run = judged.robustness.run
    assert run.sampled is not None and run.margins is not None
    panels = {}
    monkeypatch.setattr(plots_robust, "metric_histograms_figure", lambda p: panels.update((t, v) for t, v, *_ in p))
    robustness_context(cfg, lambda fig, key, caption: None, fmt_num, judged)
    sampled = [s.tilt_loop_sampled.phase_margin_deg for s in run.sampled]
    assert list(panels["tilt loop, sampled: phase margin"]) == sampled
    assert "tilt loop: phase margin" not in panels  # the continuous loop is not the firmware's
    continuous = list(run.margins.values[:, FIELDS.index("phase_margin_deg")])  # the batch margins
    assert sampled != continuous


@pytest.mark.slow
def test_the_robustness_section_names_a_failing_nominal_robot_and_marks_broken_limits(tmp_path):
    """The report's worst-sample table marks the values that break a limit, leaves out those the same in
    every sample, and says when the nominal robot itself fails; the same words as `balbot robust`."""
    from balbot_cli.cli import app

    text = (ROOT / "examples" / "robust.toml").read_text(encoding="utf-8")
    text = text.replace("max_sensitivity_db = 6.0", "max_sensitivity_db = 5.0")
    text = text.replace("samples = 1000", "samples = 12").replace("points = [41, 41]", "points = [5, 5]")
    cfg = tmp_path / "r.toml"
    cfg.write_text(text, encoding="utf-8")
    out = tmp_path / "r.html"
    r = CliRunner().invoke(app, ["report", "-c", str(cfg), "--out", str(out)])
    assert r.exit_code == 0, r.stderr
    page = out.read_text(encoding="utf-8")
    assert "The nominal robot itself fails (judged as every sample is): tilt_loop: max_sensitivity_db (|T|)" in page
    assert '<span class="badge fail">FAILS</span> max_sensitivity_db (|T|), limit &lt;= 5 dB' in page
    assert "The same in every sample (no worst one):" in page and "saturated_time = 0 s" in page
