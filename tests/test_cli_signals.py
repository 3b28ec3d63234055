"""Interrupting the ``driftlab`` command with real signals, in real processes.

One rule for every command: interrupted → nothing partial left, one line on standard error,
exit status 130 (SIGINT) or 143 (SIGTERM); robots stopped.  Every test waits for an event
(a line the process printed, a file it wrote) before it sends the signal; none sleeps.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from waiting import wait_until

#: A real driftlab process (the real ``main``, its real signal handling) with one extra
#: command that holds a staged output directory open until a signal arrives.
HOLD = textwrap.dedent("""
    import sys, time
    from pathlib import Path

    import click

    from driftlab import cli
    from driftlab.output import staged_directory

    @cli.cli.command("hold")
    @click.argument("out")
    @click.option("--finish", is_flag=True)
    def hold(out, finish):
        with staged_directory(out) as tmp:
            (tmp / "result.csv").write_text("new\\n")
            if not finish:
                print("staged", flush=True)
                while True:
                    time.sleep(0.01)
        cli._done()
        print("wrote", out, flush=True)
        while not Path(out, "release").exists():
            time.sleep(0.01)

    sys.exit(cli.main(sys.argv[1:]))
""")


def start_hold(tmp_path, *args):
    script = tmp_path / "hold.py"
    script.write_text(HOLD)
    return subprocess.Popen([sys.executable, str(script), "hold", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupt_leaves_no_partial_output_and_one_line(tmp_path, sig, status):
    out = tmp_path / "results"
    out.mkdir()
    (out / "result.csv").write_text("old\n")
    proc = start_hold(tmp_path, out)
    assert proc.stdout.readline() == "staged\n"  # inside the staged directory now
    assert any(p.name.startswith(".results.partial-") for p in tmp_path.iterdir())
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == status
    assert stderr == f"driftlab: interrupted ({sig.name})\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hold.py", "results"]  # no .partial-* left
    assert (out / "result.csv").read_text() == "old\n"


class Stop(Exception):
    pass


def signal_when_made(monkeypatch, name: str) -> None:
    """SIGTERM (raising Stop) sent from inside ``os.<name>`` the moment it has made its file: where
    tempfile.mkdtemp / mkstemp would still be between the making and the return."""
    real = getattr(os, name)

    def made_then_signalled(*args, **kwargs):
        made = real(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGTERM)
        return made

    def stop(signum, frame):
        raise Stop

    signal.signal(signal.SIGTERM, stop)  # (restore_sigterm puts the test runner's back)
    monkeypatch.setattr(os, name, made_then_signalled)


@pytest.fixture
def restore_sigterm():
    previous = signal.getsignal(signal.SIGTERM)
    yield
    signal.signal(signal.SIGTERM, previous)


def test_a_signal_the_moment_the_staged_directory_is_made_leaves_nothing(tmp_path, monkeypatch, restore_sigterm):
    """The moment the test of an interrupted `reproduce` signals at: the directory exists, and the
    code that removes it must already be in charge of it."""
    from driftlab.output import staged_directory

    signal_when_made(monkeypatch, "mkdir")
    with pytest.raises(Stop):
        with staged_directory(tmp_path / "out"):
            pytest.fail("the signal is raised before the body")
    monkeypatch.undo()
    assert list(tmp_path.iterdir()) == []


def test_a_signal_the_moment_an_atomic_files_temporary_is_made_leaves_nothing(tmp_path, monkeypatch, restore_sigterm):
    """The same for write_text_atomic's temporary file: no stray ``.name.*`` file, the old file kept."""
    from driftlab.output import write_text_atomic

    (tmp_path / "state.json").write_text("old")
    signal_when_made(monkeypatch, "open")
    with pytest.raises(Stop):
        write_text_atomic(tmp_path / "state.json", "new")
    monkeypatch.undo()
    assert [p.name for p in tmp_path.iterdir()] == ["state.json"] and (tmp_path / "state.json").read_text() == "old"


def test_a_signal_after_the_output_is_in_place_changes_nothing(tmp_path):
    out = tmp_path / "results"
    proc = start_hold(tmp_path, out, "--finish")
    assert proc.stdout.readline() == f"wrote {out}\n"
    proc.send_signal(signal.SIGINT)
    (out / "release").write_text("")
    stdout, stderr = proc.communicate(timeout=120)
    assert (proc.returncode, stdout, stderr) == (0, "", "")
    assert (out / "result.csv").read_text() == "new\n"


def test_reproduce_interrupted_while_writing_leaves_nothing(tmp_path):
    out = tmp_path / "sim"
    proc = subprocess.Popen([sys.executable, "-m", "driftlab", "reproduce", "simulation", "--reps", "2",
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    staged = wait_until(lambda: proc.poll() is not None
                        or any(p.name.startswith(".sim.partial-") for p in tmp_path.iterdir()))
    assert staged
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert not any(p.name.startswith(".sim.partial-") for p in tmp_path.iterdir())
    if proc.returncode == 143:  # the signal came while the results were staged
        assert stderr == "driftlab: interrupted (SIGTERM)\n" and not out.exists()
    else:  # it came after they were in place: nothing changes
        assert proc.returncode == 0 and (out / "report.md").exists(), stderr


ROBOTS = '[[robot]]\nname = "GPR"\ncolour = "#00ff00"\nvirtual = "GPR"\n'


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_drive_interrupted_stops_prints_its_summary_and_exits_as_interrupted(tmp_path, sig, status):
    robots = tmp_path / "robots.toml"
    robots.write_text(ROBOTS)
    run = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "driftlab", "drive", "--robots", str(robots), "--out", str(run),
                             "--minutes", "30"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "DRIFTLAB_HOME": str(tmp_path)})

    def sampled():
        try:
            return sum(json.loads((run / "state.json").read_text())["samples"]) > 0
        except (OSError, ValueError, KeyError):
            return False

    assert wait_until(lambda: sampled() or proc.poll() is not None) and proc.poll() is None
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == status, stderr
    assert f"stopped by {sig.name}" in stdout
    assert stderr == f"driftlab: interrupted ({sig.name})\n"
    state = json.loads((run / "state.json").read_text())
    assert sum(state["samples"]) > 0
