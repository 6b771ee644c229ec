"""The TAO window (eq. 6) equals a naive list FIFO."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.rl import tao


@pytest.mark.parametrize("history", [1, 3, 20])
def test_window_equals_naive_fifo(history):
    rng = np.random.default_rng(history)
    obs = rng.uniform(size=(30, 23)).astype(np.float32)
    window = tao.init_window(jnp.asarray(obs[0]), history)
    fifo = [obs[0]] * history  # H copies of o_0, oldest first
    assert window.shape == (history, 23)
    np.testing.assert_array_equal(window, np.stack(fifo))
    push = jax.jit(tao.push_window)
    for k in range(1, 30):
        window = push(window, jnp.asarray(obs[k]))
        fifo = fifo[1:] + [obs[k]]
        np.testing.assert_array_equal(window, np.stack(fifo))
        # eq. (6): rows are o_max(0, k-H+1) .. o_k
        ref = obs[[max(0, k - history + 1 + j) for j in range(history)]]
        np.testing.assert_array_equal(window, ref)


def test_vmap_and_scan():
    obs = jax.random.uniform(jax.random.PRNGKey(0), (4, 10, 23))  # 4 envs, 10 steps
    windows = jax.vmap(lambda o: tao.init_window(o, 5))(obs[:, 0])
    assert windows.shape == (4, 5, 23)

    def body(w, o):
        w = jax.vmap(tao.push_window)(w, o)
        return w, w

    final, _ = jax.lax.scan(body, windows, jnp.swapaxes(obs[:, 1:], 0, 1))
    for e in range(4):
        np.testing.assert_array_equal(final[e], obs[e, 5:10])


def test_reset_window_where():
    w = tao.init_window(jnp.zeros(3), 4)
    o = jnp.ones(3)
    np.testing.assert_array_equal(tao.reset_window_where(False, w, o), tao.push_window(w, o))
    np.testing.assert_array_equal(tao.reset_window_where(True, w, o), jnp.ones((4, 3)))


def test_bad_history():
    with pytest.raises(ValueError, match="history"):
        tao.init_window(jnp.zeros(3), 0)


def test_forget_past_keeps_the_last_rows_and_pads_as_at_reset():
    obs = jax.random.uniform(jax.random.PRNGKey(0), (30, 23))
    window = tao.init_window(obs[0], 20)
    for o in obs[1:]:
        window = tao.push_window(window, o)  # (20, 23): obs[10:30]
    np.testing.assert_array_equal(tao.forget_past(window, 20), window)
    np.testing.assert_array_equal(tao.forget_past(window, 1), tao.init_window(obs[-1], 20))  # as at reset
    kept = tao.forget_past(window, 3)
    np.testing.assert_array_equal(kept[-3:], obs[-3:])
    np.testing.assert_array_equal(kept[:-3], np.broadcast_to(obs[-3], (17, 23)))
    with pytest.raises(ValueError, match="keep must lie in"):
        tao.forget_past(window, 0)
