"""The ``cimpc`` command line through real subprocesses: progress on a terminal, output paths,
Ctrl-C, one-line usage errors, exit codes, defaults, --config, --seed and --live.

Short runs on cheap scenarios (pushbot-push and hopper-in-place on Drake's plant, 1-2 s).
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import pty
import re
import select
import signal
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent / "cimpc"
CMD = [str(BIN)] if BIN.is_file() else [sys.executable, "-m", "cimpc_drake.cli"]
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "COLUMNS": "150"}
ENV.pop("CIMPC_DEBUG", None)
TIMEOUT = 240  # s, generous on a busy 2-core machine


def cimpc(*args, timeout=TIMEOUT, **kwargs) -> subprocess.CompletedProcess:
    """Run ``cimpc args...`` with stderr and stdout captured (neither is a terminal)."""
    return subprocess.run(CMD + [str(a) for a in args], capture_output=True, text=True, env=ENV,
                          stdin=subprocess.DEVNULL, timeout=timeout, **kwargs)


def cimpc_on_terminal(*args, interrupt_when: str | None = None, timeout=TIMEOUT):
    """Run ``cimpc args...`` with stderr on a pseudo-terminal (stdout captured); with
    ``interrupt_when``, send SIGINT once that text has appeared on the terminal.
    Returns (exit code, stdout, terminal text)."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 150, 0, 0))
    proc = subprocess.Popen(CMD + [str(a) for a in args], stdout=subprocess.PIPE, stderr=slave,
                            stdin=subprocess.DEVNULL, env=ENV)
    os.close(slave)
    chunks, sent, t0 = [], False, time.monotonic()
    try:
        while True:
            ready, _, _ = select.select([master], [], [], 0.1)
            if ready:
                try:
                    data = os.read(master, 65536)
                except OSError:  # EIO: the terminal's last writer is gone
                    data = b""
                if not data and proc.poll() is not None:
                    break
                chunks.append(data)
            elif proc.poll() is not None:
                break
            text = b"".join(chunks).decode(errors="replace")
            if interrupt_when and not sent and interrupt_when in text:
                proc.send_signal(signal.SIGINT)
                sent = True
            if time.monotonic() - t0 > timeout:
                proc.kill()
                raise AssertionError(f"cimpc {' '.join(map(str, args))} did not finish in {timeout} s:\n{text}")
        out = proc.stdout.read().decode()
        rc = proc.wait(timeout=30)
    finally:
        os.close(master)
        if proc.poll() is None:
            proc.kill()
    if interrupt_when:
        assert sent, f"never saw {interrupt_when!r} on the terminal:\n{b''.join(chunks).decode(errors='replace')}"
    return rc, out, b"".join(chunks).decode(errors="replace")


def summary_of(stdout: str) -> dict:
    return json.loads(stdout[stdout.index("{"):])


def assert_one_line_error(proc, *needles):
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])


def recording_end_time(html: str) -> float:
    """Last keyframe time (s) of the Meshcat animation embedded in a StaticHtml recording
    (read from its msgpack payload: the ``fps`` of the clip and the integer ``time`` of each key)."""
    blobs = re.findall(r'base64,([A-Za-z0-9+/=]+)"', html)
    anim = [base64.b64decode(b) for b in blobs]
    anim = [b for b in anim if b"set_animation" in b]
    assert anim, "no animation in the recording"
    data = anim[-1]
    fps = struct.unpack(">d", data[data.index(b"\xa3fps\xcb") + 5:][:8])[0]
    frames = []
    for m in re.finditer(rb"\xa4time(?:([\x00-\x7f])|\xcc(.)|\xcd(..)|\xce(....))", data, re.S):
        a, b, c, d = m.groups()
        frames.append(a[0] if a else b[0] if b else struct.unpack(">H", c)[0] if c else struct.unpack(">I", d)[0])
    return max(frames) / fps


WEAK = "input_limits: [0.01, 0.01]\n"  # hopper: too weak to hop, it sinks below its fall height in < 1 s


# ---------------------------------------------------------------- 1. progress

def test_progress_bar_on_a_terminal(tmp_path):
    rc, out, term = cimpc_on_terminal("run", "pushbot-push", "--duration", "2")
    assert rc == 0, term
    assert "pushbot-push (drake)" in term and "s simulated" in term, term
    assert "2.00/2.00 s simulated" in term, term  # the bar reaches the end
    assert re.search(r"RTF \d+\.\d\dx", term), term
    assert re.search(r"solve p95 \d+\.\d ms", term), term
    assert re.search(r"\d\d:\d\d<\d\d:\d\d", term), term  # elapsed<remaining (ETA)
    assert summary_of(out)["success"] is True


def test_no_progress_with_quiet_on_a_terminal():
    rc, out, term = cimpc_on_terminal("run", "pushbot-push", "--duration", "1", "--quiet")
    assert rc == 0, term
    assert "simulated" not in term and "RTF" not in term, term


def test_progress_helper_follows_the_terminal(monkeypatch):
    """The reusable helper (benchmarks, reference generation, experiments): on for a terminal only."""
    from cimpc_drake.progress import progress_bar, progress_enabled

    master, slave = pty.openpty()
    try:
        with open(slave, "w", closefd=False) as tty_stream, open(os.devnull, "w") as pipe_like:
            assert progress_enabled(stream=tty_stream) and not progress_enabled(True, stream=tty_stream)
            assert not progress_enabled(stream=pipe_like)
            monkeypatch.setattr(sys, "stderr", tty_stream)
            assert not progress_bar(range(3), quiet=False).disable
            assert progress_bar(range(3), quiet=True).disable
            monkeypatch.setattr(sys, "stderr", pipe_like)
            assert progress_bar(range(3)).disable
    finally:
        os.close(master)
        os.close(slave)


# ------------------------------------------------- 2. nothing lost; 4. exit codes; 5. defaults

def test_outputs_written_to_created_folders_default_plant_drake_and_seed(tmp_path):
    js, rec = tmp_path / "a" / "b" / "s.json", tmp_path / "c" / "r.html"
    p = cimpc("run", "pushbot-push", "--duration", "1", "--json", js, "--record", rec, "--seed", "7")
    assert p.returncode == 0, p.stderr
    assert "simulated" not in p.stderr and "RTF" not in p.stderr  # not a terminal: no bar
    s = json.loads(js.read_text())
    assert s == summary_of(p.stdout)
    assert s["plant"] == "drake" and s["seed"] == 7 and s["success"] is True and s["interrupted"] is False
    assert s["sim_time_s"] == pytest.approx(1.0)
    assert abs(recording_end_time(rec.read_text()) - 1.0) <= 0.05


def test_bad_output_path_fails_before_simulating(tmp_path):
    (tmp_path / "file").write_text("x")
    rec = tmp_path / "r.html"
    t0 = time.monotonic()
    p = cimpc("run", "pushbot-push", "--duration", "30", "--record", rec, "--json", tmp_path / "file" / "s.json")
    assert p.returncode == 2
    assert_one_line_error(p, "--json", "is a file, not a folder")
    assert p.stdout == "" and not rec.exists()
    assert time.monotonic() - t0 < 60  # 30 s simulated would take longer; nothing was simulated


def test_output_failing_at_the_end_keeps_the_others(tmp_path):
    if not Path("/dev/full").exists():
        pytest.skip("needs /dev/full (a path that opens but cannot be written)")
    rec = tmp_path / "r.html"
    p = cimpc("run", "pushbot-push", "--duration", "1", "--json", "/dev/full", "--record", rec)
    assert p.returncode == 3, p.stderr
    assert re.search(r"could not write --json /dev/full: .*No space left", p.stderr), p.stderr
    assert "Traceback" not in p.stderr
    assert summary_of(p.stdout)["success"] is True  # the summary still reached stdout
    assert rec.stat().st_size > 0 and abs(recording_end_time(rec.read_text()) - 1.0) <= 0.05


def test_failed_criterion_exits_1_with_the_summary(tmp_path):
    cfg = tmp_path / "weak.yaml"
    cfg.write_text(WEAK)
    js = tmp_path / "s.json"
    p = cimpc("run", "hopper-in-place", "--duration", "1", "--config", cfg, "--json", js)
    assert p.returncode == 1, p.stderr
    s = json.loads(js.read_text())
    assert s["success"] is False and s["failure_reason"].startswith("fell")
    assert s["config"] == str(cfg) and s["controller"]["input_limits"] == [0.01, 0.01]
    assert s["controller"]["horizon"] > 0  # the fields the YAML leaves out keep the scenario's values
    assert "failed its success criterion: fell" in p.stderr


def test_reference_generate_and_check_outputs(tmp_path):
    """--out and --json: folders created, checked before the (here instant) optimisation."""
    out, js = tmp_path / "new" / "u.npz", tmp_path / "other" / "c.json"
    p = cimpc("reference", "generate", "pushbot_upright", "--out", out)
    assert p.returncode == 0, p.stderr
    assert out.is_file() and summary_of(p.stdout)["file"] == str(out)
    p = cimpc("reference", "check", "pushbot_upright", "--file", out, "--json", js, "--no-replay")
    assert p.returncode == 0, p.stderr
    assert json.loads(js.read_text())["dynamics_defect"] <= 1e-9
    (tmp_path / "file").write_text("x")
    p = cimpc("reference", "generate", "pushbot_upright", "--out", tmp_path / "file" / "u.npz")
    assert p.returncode == 2
    assert_one_line_error(p, "--out", "is a file, not a folder")


def test_sigint_writes_the_partial_summary_and_recording(tmp_path):
    js, rec = tmp_path / "s.json", tmp_path / "r.html"
    rc, out, term = cimpc_on_terminal("run", "pushbot-push", "--duration", "120", "--json", js, "--record", rec,
                                      interrupt_when="RTF")
    assert rc == 130, term
    s = json.loads(js.read_text())
    assert s == summary_of(out)
    assert s["interrupted"] is True and s["success"] is False and "interrupted" in s["failure_reason"]
    assert 0 < s["sim_time_s"] < 120 and s["duration_s"] == 120
    assert s["policy"]["updates"] >= 1
    assert abs(recording_end_time(rec.read_text()) - s["sim_time_s"]) <= 0.05
    assert "interrupted at" in term and "Traceback" not in term


def test_internal_error_exits_3_traceback_only_with_debug(tmp_path):
    # cwd away from the checkout: `python -c` puts the cwd first on sys.path, and the source
    # tree's cimpc_drake/ has no diagrams subpackage (it is mapped there only when installed)
    code = ("import sys, cimpc_drake.diagrams as d\n"
            "def boom(*a, **k):\n    raise RuntimeError('solver exploded')\n"
            "d.run_scenario = boom\n"
            "from cimpc_drake.cli import main\nraise SystemExit(main(sys.argv[1:]))\n")
    base = [sys.executable, "-c", code, "run", "pushbot-push", "--duration", "0.5"]
    p = subprocess.run(base, capture_output=True, text=True, env=ENV, timeout=TIMEOUT, cwd=tmp_path)
    assert p.returncode == 3
    assert_one_line_error(p, "internal error: RuntimeError: solver exploded", "--debug")
    for debug in (base + ["--debug"], base[:3] + ["--debug"] + base[3:]):  # after or before the command
        p = subprocess.run(debug, capture_output=True, text=True, env=ENV, timeout=TIMEOUT, cwd=tmp_path)
        assert p.returncode == 3 and "Traceback" in p.stderr and "solver exploded" in p.stderr


# ---------------------------------------------------------------- 3. clean errors

CONFIGS = {
    "unknown_field": ("horizont: 5\n", "horizont"),
    "wrong_type": ("horizon: abc\n", "--config"),
    "float_for_int": ("horizon: 2.5\n", "horizon"),
    "not_yaml": ("q_weights: [1, 2\n", "--config"),
    "not_a_mapping": ("- 1\n", "--config"),
    "bad_value": ("kappa: -1.0\n", "kappa"),
    "wrong_length": ("q_weights: [1.0]\n", "q_weights"),
}


@pytest.mark.parametrize("args, needles", [
    (["run", "pushbot-push", "--duration", "-1"], ["--duration", "positive"]),
    (["run", "pushbot-push", "--duration", "0"], ["--duration"]),
    (["run", "pushbot-push", "--duration", "nan"], ["--duration"]),
    (["run", "pushbot-push", "--duration", "inf"], ["--duration"]),
    (["run", "pushbot-push", "--substeps", "0"], ["--substeps"]),
    (["run", "pushbot-push", "--seed", "-1"], ["--seed"]),
    (["run", "pushbot-push", "--plant", "mujoco"], ["--plant", "mujoco"]),
    (["run", "no-such-scenario"], ["scenario", "unknown scenario 'no-such-scenario'", "pushbot-push"]),
    (["run", "pushbot-push", "--config", "/no/such/file.yaml"], ["--config", "no such file"]),
    (["run", "pushbot-push", "--plot", "out.xyz"], ["--plot"]),
    (["reference", "check", "no_such_motion"], ["name", "unknown reference"]),
    (["reference", "generate", "hopper_in_place", "--out", "x.txt"], ["--out", ".npz"]),
    (["frobnicate"], ["frobnicate"]),
])
def test_bad_argument_is_one_line_exit_2(args, needles, tmp_path):
    p = cimpc(*args, cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    assert_one_line_error(p, *needles)
    assert p.stdout == ""


@pytest.mark.parametrize("name", list(CONFIGS))
def test_bad_config_is_one_line_exit_2(name, tmp_path):
    text, needle = CONFIGS[name]
    cfg = tmp_path / "c.yaml"
    cfg.write_text(text)
    p = cimpc("run", "pushbot-push", "--duration", "0.5", "--config", cfg)
    assert p.returncode == 2, p.stderr
    assert_one_line_error(p, needle)


# ---------------------------------------------------------------- 6. live view

def _listening_addresses(port: int) -> set[str]:
    """Local addresses (hex, as in /proc/net/tcp{,6}) listening on ``port``."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(table):
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            addr, hexport = fields[1].split(":")
            if int(hexport, 16) == port and fields[3] == "0A":  # LISTEN
                found.add(addr)
    return found


def test_live_serves_on_localhost_and_paces_at_real_time(tmp_path):
    if not os.path.exists("/proc/net/tcp"):
        pytest.skip("needs Linux /proc/net/tcp to see the listening address")
    duration = 2.0
    proc = subprocess.Popen(CMD + ["run", "pushbot-push", "--duration", str(duration), "--live"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                            env=ENV, text=True)
    try:
        url = None
        for line in proc.stderr:
            m = re.match(r"meshcat: (http://localhost:(\d+))", line)
            if m:
                url, port = m.group(1), int(m.group(2))
                break
        assert url, "no Meshcat URL printed"
        addrs = _listening_addresses(port)  # the server is up while the run goes on
        assert addrs and addrs <= {"0100007F", "00000000000000000000000001000000"}, addrs  # 127.0.0.1 / ::1
        out, err = proc.communicate(timeout=TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    s = summary_of(out)
    assert s["sim_time_s"] == pytest.approx(duration)
    assert s["wall_time_s"] >= 0.95 * duration  # paced by the Simulator's target real-time rate 1


def test_help_lists_the_new_options():
    p = cimpc("run", "--help")
    assert p.returncode == 0
    for opt in ("--plant", "--config", "--seed", "--live", "--quiet", "--debug", "--record", "--plot", "--json"):
        assert opt in p.stdout
    assert "MultibodyPlant (default)" in " ".join(p.stdout.split())


def test_run_scenario_monitor_stops_early_and_keeps_the_logs():
    """The hook under ``cimpc run``: a monitor's request_stop ends the run after the current step."""
    from cimpc_drake.diagrams import SCENARIOS, run_scenario
    from cimpc_drake.progress import SimulationProgress

    sc = SCENARIOS["pushbot-push"](plant="drake")
    progress = SimulationProgress(5.0, solve_times=sc.live_solve_times, quiet=True)

    def monitor(context):
        if context.get_time() >= 0.3:
            progress.request_stop("enough")
        return progress(context)

    res = run_scenario(sc, 5.0, monitor=monitor)
    assert res.interrupted and not res.success and "enough" in res.failure_reason
    assert 0.3 <= res.sim_time_s <= 0.3 + 2e-3
    assert res.t[-1] == pytest.approx(res.sim_time_s, abs=1e-2) and len(res.solve_ms) >= 7
    s = res.summary(sc.reference, sc.reference.h * 1e3)
    assert s["interrupted"] is True and s["sim_time_s"] == res.sim_time_s


def test_output_checks_leave_files_alone_and_reject_folders_and_duplicates(tmp_path):
    from cimpc_drake.cli_args import UsageError
    from cimpc_drake.outputs import Outputs, check_output_path

    old = tmp_path / "old.json"
    old.write_text("keep")
    assert check_output_path("--json", str(old)) == old and old.read_text() == "keep"
    new = tmp_path / "x" / "y" / "new.html"
    assert check_output_path("--record", str(new)) == new and new.parent.is_dir() and not new.exists()
    with pytest.raises(UsageError, match="--plot: .* is a folder"):
        check_output_path("--plot", str(tmp_path))
    outs = Outputs()
    outs.add("--json", str(old))
    with pytest.raises(UsageError, match="--record: .* is also the path of --json"):
        outs.add("--record", str(tmp_path / "." / "old.json"))
    assert not outs.write("--json", lambda p: (_ for _ in ()).throw(OSError("disk on fire")))
    assert "disk on fire" in outs.failures["--json"] and old.read_text() == "keep"
