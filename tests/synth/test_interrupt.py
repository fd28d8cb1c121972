"""``synth --jobs 2`` ends soon after Ctrl-C or SIGTERM: its worker pool is terminated, not drained."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest

from tests.fixtures.cli import CHILD_ENV, module_command

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("how", ["ctrl-c", "sigterm"])
def test_a_signal_ends_a_parallel_synth_within_seconds(tmp_path, how):
    out = tmp_path / "synth"
    # Ctrl-C's default action in the child, as in a terminal's foreground: a suite run as a background
    # job (``bash .ci/run &``) ignores SIGINT, every child inherits that, and the synth ran to its end.
    child = subprocess.Popen(module_command("synth", out, "-n", 60, "--size", "128x384", "--jobs", 2),
                             env=CHILD_ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not any(out.rglob("*.png")) and time.monotonic() < deadline and child.poll() is None:
        time.sleep(0.1)
    assert child.poll() is None, "synth ended before it could be interrupted"
    sent = time.monotonic()
    if how == "ctrl-c":
        os.killpg(child.pid, signal.SIGINT)  # a terminal sends it to the whole foreground group
    else:
        child.send_signal(signal.SIGTERM)
    _, stderr = child.communicate(timeout=60)
    waited = time.monotonic() - sent
    assert child.returncode != 0 and "Traceback" not in stderr
    # Draining the queue took over 10 s before; terminating the pool ends it in well under that.
    assert waited < 5, f"{how} took {waited:.1f} s to end synth"
