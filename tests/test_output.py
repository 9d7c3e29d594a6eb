"""The one atomic writer of every output (balbot_cli.cli.output), tested at its own layer."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from cli_run import EXAMPLE, write

from balbot_cli.cli import output
from balbot_cli.cli.output import OutputError, check_file_target, check_folder_target, write_file, write_folder


def test_write_file_replaces_atomically_and_keeps_mode(tmp_path):
    f = tmp_path / "a.txt"
    write_file(f, "one")
    assert f.read_text() == "one" and f.stat().st_mode & 0o777 == 0o644
    f.chmod(0o600)
    write_file(f, b"two")
    assert f.read_bytes() == b"two" and f.stat().st_mode & 0o777 == 0o600
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_write_file_creates_missing_parents_and_removes_them_on_failure(tmp_path):
    deep = tmp_path / "x" / "y" / "a.txt"
    write_file(deep, "ok")
    assert deep.read_text() == "ok"

    def producer():
        raise RuntimeError("cannot draw")

    other = tmp_path / "p" / "q" / "b.txt"
    with pytest.raises(OutputError, match=r"^--junit .*b\.txt: cannot write: RuntimeError: cannot draw$"):
        write_file(other, producer, option="--junit")
    assert not (tmp_path / "p").exists()


def test_write_file_failure_leaves_the_old_file(tmp_path, monkeypatch):
    f = tmp_path / "a.txt"
    f.write_text("old")

    def boom(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(output.os, "replace", boom)
    with pytest.raises(OutputError, match="No space left on device"):
        write_file(f, "new", option="--summary")
    assert f.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_write_file_through_a_symlink_keeps_the_link(tmp_path):
    real = tmp_path / "real.md"
    real.write_text("old")
    link = tmp_path / "link.md"
    link.symlink_to(real)
    write_file(link, "new")
    assert link.is_symlink() and real.read_text() == "new"


def test_write_folder_all_or_nothing(tmp_path, monkeypatch):
    target = tmp_path / "out"
    target.mkdir()
    (target / "keep.txt").write_text("mine")
    (target / "b.png").write_bytes(b"old png")
    n = []

    def second_fails():
        n.append(1)
        raise RuntimeError("disk on fire")

    with pytest.raises(OutputError, match=r"^--out .*out: cannot write b\.png: RuntimeError: disk on fire$"):
        write_folder(target, {"a.json": "{}", "b.png": second_fails, "c.csv": "x"})
    assert sorted(p.name for p in target.iterdir()) == ["b.png", "keep.txt"]
    assert (target / "b.png").read_bytes() == b"old png"
    written = write_folder(target, {"a.json": "{}", "b.png": lambda: b"new", "c.csv": "x"})
    assert [p.name for p in written] == ["a.json", "b.png", "c.csv"]
    assert sorted(p.name for p in target.iterdir()) == ["a.json", "b.png", "c.csv", "keep.txt"]
    assert all((target / q).stat().st_mode & 0o777 == 0o644 for q in ("a.json", "b.png", "c.csv"))


def test_write_folder_stages_inside_the_target_and_cleans_up(tmp_path, monkeypatch):
    import tempfile

    seen = []
    real = tempfile.mkdtemp

    def spy(*args, **kwargs):
        seen.append(kwargs["dir"])
        return real(*args, **kwargs)

    monkeypatch.setattr(output.tempfile, "mkdtemp", spy)
    target = tmp_path / "new" / "figs"
    write_folder(target, {"a": "1", "b": "2"})
    assert [os.fspath(d) for d in seen] == [os.fspath(target)]
    # a rename failing half-way: each file is old or new, no temp folder left
    real_replace = os.replace
    calls = []

    def flaky(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        real_replace(src, dst)

    monkeypatch.setattr(output.os, "replace", flaky)
    with pytest.raises(OutputError, match="No space left"):
        write_folder(target, {"a": "3", "b": "4"})
    assert sorted(p.name for p in target.iterdir()) == ["a", "b"]
    assert (target / "a").read_text() == "3" and (target / "b").read_text() == "2"


def test_write_folder_removes_new_parents_on_failure(tmp_path):
    def boom():
        raise ValueError("bad")

    with pytest.raises(OutputError):
        write_folder(tmp_path / "x" / "y" / "z", {"a": boom})
    assert list(tmp_path.iterdir()) == []


def test_write_folder_refuses_a_file_and_bad_names(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(OutputError, match="exists and is not a folder"):
        write_folder(f, {"a": "1"})
    with pytest.raises(ValueError):
        write_folder(tmp_path, {"../a": "1"})


def test_targets_are_checked_before_any_work(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(OutputError, match="is a folder"):
        check_file_target("--junit", tmp_path)
    with pytest.raises(OutputError, match="is not a folder"):
        check_file_target("--junit", f / "j.xml")
    with pytest.raises(OutputError, match="exists and is not a folder"):
        check_folder_target("--out", f)
    check_file_target("--junit", tmp_path / "new" / "j.xml")  # missing parents are fine
    check_folder_target("--out", tmp_path / "new" / "dir")
    check_file_target("--junit", None)


def test_sigterm_removes_the_staging_folder(tmp_path):
    """A killed run (SIGTERM) unwinds like Ctrl-C: no hidden folder, exit 143, one line."""
    script = textwrap.dedent(
        f"""
        import os, signal, sys, time
        from pathlib import Path
        from balbot_cli.cli.common import guarded
        from balbot_cli.cli.output import write_folder

        def slow():
            Path({str(tmp_path / "started")!r}).write_text("1")
            time.sleep(30)
            return b"never"

        def run():
            write_folder(Path({str(tmp_path / "out")!r}), {{"a.csv": "x" * 1000, "b.csv": slow}})

        import typer
        try:
            guarded(run)
        except typer.Exit as exc:
            sys.exit(exc.exit_code)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE, text=True)
    for _ in range(200):
        if (tmp_path / "started").exists():
            break
        proc.poll()
        assert proc.returncode is None, proc.stderr.read() if proc.stderr else ""
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 143, err
    assert err.strip() == "balbot: error: terminated"
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_sigterm_during_simulate_out_of_a_long_run_leaves_nothing(tmp_path):
    """``simulate --out`` killed while it writes a long run: exit 143, one line, no staging folder."""
    cfg = write(tmp_path, EXAMPLE.replace("duration = 20.0", "duration = 600.0"))
    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-c",
        "from balbot_cli.cli import app; app()",
        "simulate",
        "line",
        "-c",
        str(cfg),
        "-o",
        str(out),
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    staged = False
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if out.exists() and any(p.name.startswith(".balbot-") for p in out.iterdir()):
            staged = True
            break
        time.sleep(0.01)
    assert staged, "the run ended before it wrote anything"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert err.strip() == "balbot: error: terminated"
    assert not out.exists() or not any(p.name.startswith(".balbot-") for p in out.iterdir())
    assert not out.exists() or not list(out.iterdir())  # nothing half-written
