"""Run by test_training.py in a fresh process with two forced host devices: a run with its seeds
sharded over both devices must give exactly the parameters of the same run on one device."""
import os
import sys
import tempfile

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from test_training import TINY  # noqa: E402

from jaxnav.experiment import Run, RunConfig, run  # noqa: E402

assert jax.local_device_count() == 2, jax.devices()
config = RunConfig(algorithm="tao_td3", seeds=2, episodes=3, eval_every=3, eval_episodes=2, hp=TINY)
quiet = lambda *a, **k: None
with tempfile.TemporaryDirectory() as tmp:
    sharded_runner = Run(config)
    assert sharded_runner.sharding.mesh.size == 2
    sharded = run(config, os.path.join(tmp, "two"), log=quiet, runner=sharded_runner)
    single = run(config, os.path.join(tmp, "one"), log=quiet, runner=Run(config, devices=jax.local_devices()[:1]))
jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6), sharded.agent.params, single.agent.params)
leaf = jax.tree.leaves(sharded.agent.params)[0]
assert len(leaf.sharding.device_set) == 2, leaf.sharding
print("SHARDED-EQUAL")
