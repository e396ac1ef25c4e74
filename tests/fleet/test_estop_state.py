"""The latched e-stop across daemon restarts: the state file itself (in-process: first start,
engaged, corrupt, deleted), then a real daemon process killed with SIGKILL and started again on
the same state directory (engaged and refusing goals; cleared; the file deleted while running,
then missing at the next start: reported, engaged)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

from bridge.estop_state import MARKER, STATE_FILE, EstopStore, state_dir
from sim_firmware.launch import free_port
from tests.bridge.procs import start_daemon, watcher
from tests.fleet.rig import SCALE, SIP_TIMEOUT, sim_url, write_toml


def test_state_dir_from_config_or_systemd() -> None:
    assert state_dir(Path("/x"), {"STATE_DIRECTORY": "/var/lib/a"}) == Path("/x")
    assert state_dir(None, {"STATE_DIRECTORY": "/var/lib/a:/var/lib/b"}) == Path("/var/lib/a")
    assert state_dir(None, {}) is None


def test_first_start_then_engaged_then_errors(tmp_path: Path) -> None:
    d = tmp_path / "state"
    first = EstopStore(d)
    assert not first.load().engaged and first.error is None  # first start: clear, file written
    assert (d / MARKER).exists() and not json.loads((d / STATE_FILE).read_text())["engaged"]
    first.save(True, "engaged on cmd/estop")
    again = EstopStore(d).load()
    assert again.engaged and "before the restart" in again.detail
    assert [p.name for p in d.iterdir() if p.name.startswith(f".{STATE_FILE}.")] == []  # no tmp
    (d / STATE_FILE).write_text('{"engaged": fal')  # corrupt
    bad = EstopStore(d)
    r = bad.load()
    assert r.engaged and bad.error is not None and "corrupt" in bad.error
    bad.save(False, "cleared on cmd/estop")  # clearing heals the file and the error
    assert bad.error is None and not EstopStore(d).load().engaged
    running = EstopStore(d, verify_every=0.0)
    assert not running.load().engaged
    running.verify()
    assert running.error is None
    (d / STATE_FILE).unlink()  # deleted under a running daemon: reported at once
    running.verify()
    assert running.error is not None and "disappeared while running" in running.error
    running.save(False, "cleared on cmd/estop")
    assert running.error is None
    running.verify()
    assert running.error is None
    (d / STATE_FILE).unlink()  # it existed (marker), now gone: an error, not a first start
    gone = EstopStore(d)
    assert gone.load().engaged and gone.error is not None and "missing" in gone.error


def test_estop_survives_sigkill_and_restart(tmp_path: Path) -> None:
    state = tmp_path / "state"
    conf = write_toml(
        tmp_path / "bridge.toml", {"state": {"dir": state}, "link": {"sip_timeout": SIP_TIMEOUT}}
    )
    ep = f"tcp/127.0.0.1:{free_port()}"

    def daemon():  # type: ignore[no-untyped-def]
        return start_daemon(
            tmp_path, port=sim_url(1), endpoint=ep, scale=SCALE, extra=("--config", str(conf))
        )

    d = daemon()
    try:
        with watcher(ep, "pioneer/t1") as w:
            w.wait_for(lambda w: w.status.link == "connected", 20, "link")
            assert w.status.state_error is None and not w.status.estop
            w.put("cmd/estop", {"action": "engage"})
            w.wait_for(lambda w: w.status.estop, 5, "e-stop engaged")
        assert json.loads((state / STATE_FILE).read_text())["engaged"]
        d.stop(signal.SIGKILL)
        d = daemon()
        with watcher(ep, "pioneer/t1") as w:
            w.wait_for(lambda w: w.status.link == "connected", 20, "link after restart")
            st = w.status
            assert st.estop and st.mode == "estop" and "before the restart" in st.mode_detail
            assert st.state_error is None
            reply = w.goal(0.5, 0.0)
            assert not reply.accepted and "e-stop" in (reply.reason or "")
            w.put("cmd/estop", {"action": "clear"})
            w.wait_for(lambda w: not w.status.estop, 5, "e-stop cleared")
            assert w.goal(0.5, 0.0).accepted
            # deleted under the running daemon: status reports it within ~1 s (checked once a
            # second); a corrupt or missing file at start: test_first_start_then_engaged_...
            (state / STATE_FILE).unlink()
            w.wait_for(lambda w: "disappeared" in (w.status.state_error or ""), 5, "state_error")
        mon = [sys.executable, "-m", "bridge.monitor", "--name", "t1", "--connect", ep]
        r = subprocess.run(
            [*mon, "--once", "--wait", "5"], capture_output=True, text=True, timeout=30
        )
        assert r.returncode == 0 and "STATE    e-stop state file" in r.stdout, r.stdout + r.stderr
        d.stop(signal.SIGKILL)
        d = daemon()  # the file existed and is gone: engaged, and the error in status
        with watcher(ep, "pioneer/t1") as w:
            w.wait_for(lambda w: w.status.link == "connected", 20, "link, file gone")
            st = w.status
            assert st.estop and "missing" in (st.state_error or "")
            assert not w.goal(0.5, 0.0).accepted
    finally:
        d.stop()
    assert "Traceback" not in d.text()
