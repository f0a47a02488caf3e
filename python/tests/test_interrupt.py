"""Ctrl-C (SIGINT) stops a long call: KeyboardInterrupt within seconds, the process exits.

Each child installs Python's default SIGINT handler first: a test runner started in the
background of a shell without job control inherits SIGINT ignored, and Python then installs
no KeyboardInterrupt handler at all (the call would run to its end)."""

import signal
import subprocess
import sys
import time

import pytest

from conftest import ROOT

LONG_BATCH = """
import signal
signal.signal(signal.SIGINT, signal.default_int_handler)  # even if SIGINT came in ignored
import numpy as np, flexarm, sys
sc = flexarm.Scenario.load("scenarios/trlfj_swarm.toml")
print("start", flush=True)
try:
    flexarm.batch(sc, {"controller.alpha": np.linspace(0, 100, 100000)}, backend="cpu")
except KeyboardInterrupt:
    print("interrupted", flush=True)
    sys.exit(3)
print("finished", flush=True)
"""

LONG_ROLLOUT = """
import signal
signal.signal(signal.SIGINT, signal.default_int_handler)  # even if SIGINT came in ignored
import numpy as np, flexarm, sys
m = flexarm.Model.from_urdf("urdf/trlfj.urdf")
sim = flexarm.Simulator(m)
s = sim.rest_state()
print("start", flush=True)
try:
    sim.rollout([s] * 2, np.zeros((2, 2500000, 2)))
except KeyboardInterrupt:
    print("interrupted", flush=True)
    sys.exit(3)
print("finished", flush=True)
"""

# Scenario.run goes through the library's cancellable run (runner::run_cancellable): a
# 3000 s scenario (3e7 steps) whose set-up alone (the controller's feed-forward table, one row
# per control instant) takes about 15 s. The signal comes 1.5 s after the call starts, i.e.
# during that set-up, which stops within 2048 rows (build_controller_cancellable), as the run
# loop stops within 64 control periods.
LONG_RUN = """
import signal
signal.signal(signal.SIGINT, signal.default_int_handler)  # even if SIGINT came in ignored
import flexarm, sys
sc = flexarm.Scenario.load("scenarios/trlfj_swarm.toml", overrides={"simulation.duration": 3000.0})
print("start", flush=True)
try:
    sc.run()
except KeyboardInterrupt:
    print("interrupted", flush=True)
    sys.exit(3)
print("finished", flush=True)
"""


@pytest.mark.parametrize("code", [LONG_BATCH, LONG_ROLLOUT, LONG_RUN],
                         ids=["batch", "rollout", "scenario_run"])
def test_ctrl_c_stops_long_calls(code):
    p = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "start"
    time.sleep(1.5)
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 3, (out, err)
    assert "interrupted" in out
    latency = time.monotonic() - t0
    print(f"Ctrl-C latency {latency:.2f} s")
    assert latency < 20
    if code is LONG_RUN:
        # Interrupted during the set-up, which would otherwise end ~13 s later.
        assert latency < 5, latency
