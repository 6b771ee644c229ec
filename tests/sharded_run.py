"""Run by test_sharded.py in a fresh process with two forced host devices: a run with its seeds
sharded over both devices must give exactly the parameters of the same run on one device, and
its evaluation the same metrics."""
import os
import tempfile

import jax
import numpy as np
from test_training import MACHINERY_ENV, TINY

from jaxnav.rl.experiment import Run, RunConfig, run

assert jax.local_device_count() == 2, jax.devices()
config = RunConfig(algorithm="tao_td3", seeds=2, episodes=3, eval_every=3, eval_episodes=2, hp=TINY, env=MACHINERY_ENV)
quiet = lambda *a, **k: None
with tempfile.TemporaryDirectory() as tmp:
    sharded_runner = Run(config)
    assert sharded_runner.sharding.mesh.size == 2
    sharded = run(config, os.path.join(tmp, "two"), log=quiet, runner=sharded_runner)
    single = run(config, os.path.join(tmp, "one"), log=quiet, runner=Run(config, devices=jax.local_devices()[:1]))
jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6),
             sharded.agent.params, single.agent.params)
leaf = jax.tree.leaves(sharded.agent.params)[0]
assert len(leaf.sharding.device_set) == 2, leaf.sharding

# Evaluation shards the seeds the same way and gives the one-device metrics.
import jaxnav  # noqa: E402
from jaxnav.rl import policies, rollouts  # noqa: E402

hp = config.hparams()
stacked = jax.vmap(lambda p: policies.policy_params(p, hp))(sharded.agent.params)
env, params = jaxnav.make("dynamic-v1")
keys = rollouts.episode_keys(3, 6)
two = rollouts.evaluate(env, params, hp, stacked, keys, slots=4)
one = rollouts.evaluate(env, params, hp, stacked, keys, slots=4, devices=jax.local_devices()[:1])
for name in two:
    np.testing.assert_allclose(two[name], one[name], rtol=1e-5, atol=1e-5, err_msg=name)
print("SHARDED-EQUAL")
