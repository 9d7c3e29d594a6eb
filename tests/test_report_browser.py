"""``balbot report`` in a real browser: headless Chromium over the DevTools protocol.

The report is loaded from a file at a desktop and a phone width; the test fails on any
console error (CSP violations included), on any request other than the page itself,
on a figure with no rendered size, or when the page scrolls sideways (tables must
scroll inside their own box). A full-page screenshot is taken at each width.

Skipped when /usr/bin/chromium (or ``$BALBOT_CHROMIUM``) is missing, unless the
environment variable CI is set: then a missing browser is a failure. ``python tests/test_report_browser.py REPORT DIR``
writes the screenshots of any report to DIR (for looking at them).

The DevTools client is a minimal RFC 6455 websocket over the standard library.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import pytest

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CHROMIUM = Path(os.environ.get("BALBOT_CHROMIUM", "/usr/bin/chromium"))
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--disable-default-apps",
    "--mute-audio",
    "--hide-scrollbars",
)
DESKTOP = {"width": 1280, "height": 900, "deviceScaleFactor": 1, "mobile": False}
PHONE = {"width": 390, "height": 844, "deviceScaleFactor": 1, "mobile": True}
ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "robot.toml"


# --------------------------------------------------------------------------- websocket + CDP


class WebSocket:
    """Just enough of a websocket client for the DevTools protocol (text frames)."""

    def __init__(self, url: str, timeout: float = 30.0):
        assert url.startswith("ws://"), url
        hostport, _, path = url[5:].partition("/")
        host, _, port = hostport.partition(":")
        self.sock = socket.create_connection((host, int(port)), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        req = (
            f"GET /{path} HTTP/1.1\r\nHost: {hostport}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        )
        self.sock.sendall(req.encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError("websocket handshake: connection closed")
            head += chunk
        status, _, rest = head.partition(b"\r\n\r\n")
        if b" 101 " not in status.split(b"\r\n", 1)[0]:
            raise ConnectionError(f"websocket handshake refused: {status[:200]!r}")
        self.buf = rest

    def _read(self, n: int) -> bytes:
        while len(self.buf) < n:
            chunk = self.sock.recv(1 << 20)
            if not chunk:
                raise ConnectionError("websocket closed")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def _send_frame(self, opcode: int, payload: bytes) -> None:
        head = bytes([0x80 | opcode])
        n = len(payload)
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 1 << 16:
            head += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            head += bytes([0x80 | 127]) + struct.pack(">Q", n)
        mask = os.urandom(4)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(head + mask + masked)

    def send(self, text: str) -> None:
        self._send_frame(0x1, text.encode())

    def recv(self) -> str:
        parts: list[bytes] = []
        while True:
            b0, b1 = self._read(2)
            opcode, n = b0 & 0x0F, b1 & 0x7F
            if n == 126:
                (n,) = struct.unpack(">H", self._read(2))
            elif n == 127:
                (n,) = struct.unpack(">Q", self._read(8))
            mask = self._read(4) if b1 & 0x80 else None
            payload = self._read(n)
            if mask:
                payload = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
            if opcode == 0x9:  # ping
                self._send_frame(0xA, payload)
                continue
            if opcode == 0x8:
                raise ConnectionError("websocket closed by the browser")
            if opcode in (0x0, 0x1, 0x2):
                parts.append(payload)
                if b0 & 0x80:
                    return b"".join(parts).decode()

    def close(self) -> None:
        try:
            self._send_frame(0x8, b"")
        except OSError:
            pass
        self.sock.close()


class Browser:
    """Headless Chromium with one page, driven over the DevTools protocol."""

    def __init__(self, exe: Path = CHROMIUM):
        self.profile = tempfile.mkdtemp(prefix="balbot-chromium-")
        args = [str(exe), *FLAGS, f"--user-data-dir={self.profile}", "--remote-debugging-port=0", "about:blank"]
        self.proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port_file = Path(self.profile) / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while True:
            lines = port_file.read_text().split("\n") if port_file.exists() else []
            if len(lines) >= 2 and lines[1].strip():
                break
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise RuntimeError(f"{exe} did not start its DevTools server")
            time.sleep(0.05)
        self.ws = WebSocket(f"ws://127.0.0.1:{lines[0].strip()}{lines[1].strip()}")
        self.next_id = 0
        self.events: list[dict] = []
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.call(f"{domain}.enable", session=True)

    def call(self, method: str, session: bool = False, timeout: float = 60.0, **params: Any) -> dict:
        """Send one command and wait for its result (events meanwhile are kept)."""
        self.next_id += 1
        msg: dict[str, Any] = {"id": self.next_id, "method": method, "params": params}
        if session:
            msg["sessionId"] = self.session
        self.ws.send(json.dumps(msg))
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            reply = json.loads(self.ws.recv())
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            if "method" in reply:
                self.events.append(reply)
        raise TimeoutError(method)

    def wait_event(self, method: str, timeout: float = 60.0) -> dict:
        """Wait for an event of the page (one that already arrived counts)."""
        for i, ev in enumerate(self.events):
            if ev["method"] == method:
                return self.events.pop(i)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = json.loads(self.ws.recv())
            if msg.get("method") == method:
                return msg
            if "method" in msg:
                self.events.append(msg)
        raise TimeoutError(method)

    def load(self, url: str, metrics: dict) -> None:
        """Set the viewport and load ``url`` (waits for the load event)."""
        self.call("Emulation.setDeviceMetricsOverride", session=True, **metrics)
        self.events = [e for e in self.events if e["method"] != "Page.loadEventFired"]
        self.call("Page.navigate", session=True, url=url)
        self.wait_event("Page.loadEventFired")

    def evaluate(self, expression: str) -> Any:
        res = self.call("Runtime.evaluate", session=True, expression=expression, returnByValue=True)
        if "exceptionDetails" in res:
            raise RuntimeError(f"script failed: {res['exceptionDetails']}")
        return res["result"]["value"]

    def screenshot(self, clip: dict | None = None) -> bytes:
        """PNG of the whole page (or of ``clip``, CSS px)."""
        if clip is None:
            size = self.call("Page.getLayoutMetrics", session=True)["cssContentSize"]
            clip = {"x": 0, "y": 0, "width": size["width"], "height": size["height"]}
        res = self.call(
            "Page.captureScreenshot",
            session=True,
            format="png",
            captureBeyondViewport=True,
            clip={**clip, "scale": 1},
        )
        return base64.b64decode(res["data"])

    def problems(self) -> list[str]:
        """Console errors, exceptions and log errors seen so far."""
        out = []
        for ev in self.events:
            m, p = ev["method"], ev.get("params", {})
            if m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append("console: " + " ".join(str(a.get("value", a.get("description"))) for a in p["args"]))
            elif m == "Runtime.exceptionThrown":
                out.append("exception: " + json.dumps(p.get("exceptionDetails"))[:300])
            elif m == "Log.entryAdded" and p["entry"]["level"] == "error":
                out.append(f"log: {p['entry'].get('source')}: {p['entry'].get('text')} {p['entry'].get('url', '')}")
        return out

    def requests(self) -> list[str]:
        return [ev["params"]["request"]["url"] for ev in self.events if ev["method"] == "Network.requestWillBeSent"]

    def close(self) -> None:
        ws = getattr(self, "ws", None)
        if ws is not None:
            ws.close()
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        shutil.rmtree(self.profile, ignore_errors=True)


CHECKS_JS = r"""
(() => {
  const box = el => { const r = el.getBoundingClientRect(); return [r.width, r.height]; };
  const name = el => (el.closest('figure') || {}).id || el.tagName;
  const svgs = [...document.querySelectorAll('svg')].filter(s => !s.parentElement.closest('svg'));
  const imgs = [...document.images];
  const vw = document.documentElement.clientWidth;
  return {
    svgs: svgs.length,
    imgs: imgs.length,
    empty: svgs.filter(s => box(s).some(v => !(v > 0))).map(name)
      .concat(imgs.filter(i => box(i).some(v => !(v > 0)) || !i.complete || i.naturalWidth === 0).map(name)),
    too_wide: svgs.concat(imgs).filter(e => e.getBoundingClientRect().right > vw + 0.5).map(name),
    sections: [...document.querySelectorAll('main > section')].map(s => s.id),
    overflow_x: document.documentElement.scrollWidth - vw,
    resources: performance.getEntriesByType('resource').map(e => e.name),
    height: document.documentElement.scrollHeight,
  };
})()
"""


def _png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    return struct.unpack(">II", data[16:24])


# --------------------------------------------------------------------------- test


def _fast_config(tmp: Path, poles: str = "[-4.0, -6.0, -8.0]") -> Path:
    """The example robot with one short scenario (the browser test needs any full report)."""
    import tomlkit

    doc = tomlkit.parse(EXAMPLE.read_text(encoding="utf-8"))
    doc["controller"]["inner"]["poles"] = tomlkit.parse(f"p = {poles}")["p"]
    del doc["scenarios"]["line"]
    doc["scenarios"]["circle"]["duration"] = 4.0
    path = tmp / f"fast{abs(hash(poles)) % 1000}.toml"
    path.write_text(tomlkit.dumps(doc), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def chromium() -> Path:
    if not CHROMIUM.exists():
        if os.environ.get("CI"):
            pytest.fail(f"CI is set but {CHROMIUM} is missing: the browser test cannot run", pytrace=False)
        pytest.skip(f"{CHROMIUM} is missing (set CI to make this a failure)")
    return CHROMIUM


@pytest.fixture(scope="module")
def report_file(tmp_path_factory) -> Path:
    from typer.testing import CliRunner

    from balbot_cli.cli import app

    tmp = tmp_path_factory.mktemp("browser")
    cfg = _fast_config(tmp)
    base = _fast_config(tmp, '["-3+1j", "-3-1j", "-7"]')
    out = tmp / "report.html"
    res = CliRunner().invoke(
        app,
        ["report", "--config", str(cfg), "--baseline", str(base), "--out", str(out)],
        env={"SOURCE_DATE_EPOCH": "1700000000"},
    )
    assert res.exit_code == 0, res.stderr
    return out


def test_report_in_chromium(chromium, report_file, tmp_path):
    shots = Path(os.environ.get("BALBOT_SCREENSHOTS", tmp_path))
    shots.mkdir(parents=True, exist_ok=True)
    url = report_file.resolve().as_uri()
    browser = Browser(chromium)
    try:
        for label, metrics in (("desktop", DESKTOP), ("phone", PHONE)):
            browser.load(url, metrics)
            info = browser.evaluate(CHECKS_JS)
            assert info["sections"] == [
                "verdict", "robot", "design", "analysis", "simulations", "changes", "provenance"
            ], info["sections"]  # fmt: skip
            assert info["svgs"] + info["imgs"] == 10, info  # 6 analysis figures + 4 of the one scenario
            assert info["empty"] == [], f"{label}: figures without a rendered size: {info['empty']}"
            assert info["too_wide"] == [], f"{label}: figures wider than the screen: {info['too_wide']}"
            assert info["overflow_x"] <= 0, f"{label}: the page scrolls sideways by {info['overflow_x']} px"
            assert info["resources"] == [], f"{label}: the page loaded {info['resources']}"
            png = browser.screenshot()
            width, height = _png_size(png)
            assert width == metrics["width"] and height == info["height"] > metrics["height"], (width, height)
            (shots / f"report-{label}.png").write_bytes(png)
        assert browser.problems() == []
        others = [u for u in browser.requests() if u != url and not u.startswith("data:")]
        assert others == [], f"requests other than the report itself: {others}"
        pdf = base64.b64decode(browser.call("Page.printToPDF", session=True)["data"])
        assert pdf[:5] == b"%PDF-" and len(pdf) > 10_000
    finally:
        browser.close()


# --------------------------------------------------------------------------- manual use


def main(argv: list[str]) -> None:
    """Screenshots of a report: full pages and 1600 px tall slices, desktop, phone and print."""
    report, out = Path(argv[0]).resolve(), Path(argv[1])
    out.mkdir(parents=True, exist_ok=True)
    browser = Browser()
    try:
        for label, metrics, step in (("desktop", DESKTOP, 1600), ("phone", PHONE, 1400)):
            browser.load(report.as_uri(), metrics)
            info = browser.evaluate(CHECKS_JS)
            print(label, {k: v for k, v in info.items() if k != "resources"}, "resources:", info["resources"])
            (out / f"{label}-full.png").write_bytes(browser.screenshot())
            for i, y in enumerate(range(0, info["height"], step)):
                clip = {"x": 0, "y": y, "width": metrics["width"], "height": min(step, info["height"] - y)}
                (out / f"{label}-{i:02d}.png").write_bytes(browser.screenshot(clip))
        browser.call("Emulation.setEmulatedMedia", session=True, media="print")
        browser.load(report.as_uri(), {**DESKTOP, "width": 800})
        info = browser.evaluate(CHECKS_JS)
        for i, y in enumerate(range(0, info["height"], 1600)):
            clip = {"x": 0, "y": y, "width": 800, "height": min(1600, info["height"] - y)}
            (out / f"print-{i:02d}.png").write_bytes(browser.screenshot(clip))
        pdf = base64.b64decode(browser.call("Page.printToPDF", session=True)["data"])
        (out / "report.pdf").write_bytes(pdf)
        print("problems:", browser.problems())
        print("requests:", browser.requests())
    finally:
        browser.close()


if __name__ == "__main__":
    main(sys.argv[1:])
