"""The seed axis sharded over two devices gives the one-device run (in a fresh process, tests/sharded_run.py)."""
import os
import subprocess
import sys

import pytest


@pytest.mark.slow
def test_seed_axis_sharded_over_two_devices_equals_one_device():
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "--xla_backend_optimization_level=0")
                        + " --xla_force_host_platform_device_count=2")
    script = os.path.join(os.path.dirname(__file__), "sharded_run.py")
    out = subprocess.run([sys.executable, script], env=env, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0 and "SHARDED-EQUAL" in out.stdout, out.stdout[-2000:] + out.stderr[-4000:]
