"""scripts/memory_ablation.py cuts the past off the window in the form the policy met at reset."""
import os
import sys

import jax
import numpy as np

from jaxnav import tao

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scripts"))
from memory_ablation import forget  # noqa: E402


def test_forget_keeps_the_last_rows_and_pads_as_at_reset():
    obs = jax.random.uniform(jax.random.PRNGKey(0), (30, 23))
    window = tao.init_window(obs[0], 20)
    for o in obs[1:]:
        window = tao.push_window(window, o)  # (20, 23): obs[10:30]
    np.testing.assert_array_equal(forget(window, 20), window)
    np.testing.assert_array_equal(forget(window, 1), tao.init_window(obs[-1], 20))  # the present, as at reset
    kept = forget(window, 3)
    np.testing.assert_array_equal(kept[-3:], obs[-3:])
    np.testing.assert_array_equal(kept[:-3], np.broadcast_to(obs[-3], (17, 23)))
