"""The single-observation replay buffer equals a naive buffer of whole TAO windows."""

import collections

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.rl import replay

OBS_DIM, ACT_DIM, T_MAX = 5, 2, 50


class NaiveBuffer:
    """Plain NumPy reference: a FIFO of ``capacity`` transitions, each with both windows."""

    def __init__(self, capacity, history):
        self.h = history
        self.data = collections.deque(maxlen=capacity)

    def add_episode(self, obs, actions, rewards, terminated, length):
        live = [obs[0]] * self.h  # eq. (6): H copies of o_0, oldest first
        for k in range(length):
            window = np.stack(live)
            live = live[1:] + [obs[k + 1]]
            self.data.append(
                (window, actions[k], rewards[k], np.stack(live), float(terminated[k]))
            )

    def get(self, age):
        return self.data[len(self.data) - 1 - age]


def _episode(rng, length):
    obs = np.zeros((T_MAX + 1, OBS_DIM), np.float32)
    obs[: length + 1] = rng.uniform(size=(length + 1, OBS_DIM))
    actions = np.zeros((T_MAX, ACT_DIM), np.float32)
    actions[:length] = rng.uniform(-1, 1, size=(length, ACT_DIM))
    rewards = np.zeros((T_MAX,), np.float32)
    rewards[:length] = rng.normal(size=length)
    term = np.zeros((T_MAX,), bool)
    term[length - 1] = rng.uniform() < 0.5  # goal/collision or truncation
    return obs, actions, rewards, term, length


def _lengths(rng, n):
    # mixture of very short, medium and long (> capacity) episodes
    return [int(x) for x in rng.choice([1, 1, 2, 3, 5, 8, 13, 21, 40, 50], size=n)]


_gather = jax.jit(replay.gather, static_argnums=2)


def _compare(state, naive, history, ages):
    ages = np.asarray(ages)
    padded = np.zeros((64,), np.int32)  # fixed shape: one compilation
    padded[: len(ages)] = ages
    batch = jax.device_get(_gather(state, jnp.asarray(padded), history))
    for b, age in enumerate(ages):
        w, a, r, nw, t = naive.get(int(age))
        np.testing.assert_array_equal(batch["obs"][b], w)
        np.testing.assert_array_equal(batch["action"][b], a)
        np.testing.assert_array_equal(batch["reward"][b], r)
        np.testing.assert_array_equal(batch["next_obs"][b], nw)
        assert batch["terminated"][b] == t


@pytest.mark.parametrize("history", [4, 20])
def test_equals_naive_buffer_exact_capacity(history):
    """Enough extra slots: every one of the newest C transitions is valid and exact."""
    cap = 37
    rng = np.random.default_rng(history)
    state = replay.init(cap, OBS_DIM, ACT_DIM, extra_slots=cap + history + T_MAX)
    naive = NaiveBuffer(cap, history)
    add = jax.jit(replay.add_episode)
    nv = jax.jit(replay.num_valid, static_argnums=1)
    for length in _lengths(rng, 40):
        ep = _episode(rng, length)
        state = add(state, *[jnp.asarray(x) for x in ep])
        naive.add_episode(*ep)
        n = int(nv(state, history))
        assert n == len(naive.data)
        _compare(state, naive, history, np.arange(n))
    assert int(state.t_count) > 3 * cap  # the ring wrapped several times


@pytest.mark.parametrize("history", [4, 20])
def test_equals_naive_buffer_when_slots_are_scarce(history):
    """Few extra slots: fewer transitions are valid, but every valid one is exact."""
    cap = 37
    rng = np.random.default_rng(100 + history)
    state = replay.init(cap, OBS_DIM, ACT_DIM, extra_slots=3)
    naive = NaiveBuffer(cap, history)
    add = jax.jit(replay.add_episode)
    shrunk = False
    for length in _lengths(rng, 40):
        ep = _episode(rng, length)
        state = add(state, *[jnp.asarray(x) for x in ep])
        naive.add_episode(*ep)
        n = int(replay.num_valid(state, history))
        assert 0 <= n <= len(naive.data)
        shrunk |= n < len(naive.data)
        _compare(state, naive, history, np.arange(n))
        # the first invalid transition really needs an overwritten slot
        if n < len(naive.data):
            idx = (int(state.t_count) - 1 - n) % cap
            oldest = int(state.slot[idx]) - min(int(state.step[idx]), history - 1)
            assert oldest < int(state.s_count) - state.num_slots
    assert shrunk


def test_sample_matches_naive_for_sampled_ages():
    cap, history, bs = 37, 4, 16
    rng = np.random.default_rng(7)
    state = replay.init(cap, OBS_DIM, ACT_DIM, extra_slots=cap + history)
    naive = NaiveBuffer(cap, history)
    for length in _lengths(rng, 12):
        ep = _episode(rng, length)
        state = replay.add_episode(state, *[jnp.asarray(x) for x in ep])
        naive.add_episode(*ep)
    key = jax.random.PRNGKey(3)
    sample = jax.jit(replay.sample, static_argnums=(2, 3))
    batch = jax.device_get(sample(state, key, bs, history))
    ages = np.asarray(replay.sample_ages(state, key, bs, history))
    assert ages.min() >= 0 and ages.max() < len(naive.data)
    ref = jax.device_get(replay.gather(state, jnp.asarray(ages), history))
    for k in batch:
        np.testing.assert_array_equal(batch[k], ref[k])
    _compare(state, naive, history, ages)
    # uniform over all valid ages: many draws cover the whole range
    many = np.asarray(replay.sample_ages(state, key, 4000, history))
    assert set(many.tolist()) == set(range(len(naive.data)))


def test_can_sample_and_empty():
    state = replay.init(37, OBS_DIM, ACT_DIM)
    assert int(replay.num_valid(state, 4)) == 0
    assert not bool(replay.can_sample(state, 8, 4))
    rng = np.random.default_rng(0)
    state = replay.add_episode(state, *[jnp.asarray(x) for x in _episode(rng, 7)])
    assert not bool(replay.can_sample(state, 8, 4))
    assert bool(replay.can_sample(state, 7, 4))


def test_vmap_over_seeds_and_jit_add():
    def one(key):
        st = replay.init(37, OBS_DIM, ACT_DIM)
        obs = jax.random.uniform(key, (T_MAX + 1, OBS_DIM))
        st = replay.add_episode(
            st, obs, jnp.zeros((T_MAX, ACT_DIM)), jnp.ones((T_MAX,)), jnp.zeros((T_MAX,), bool), 9
        )
        return st, replay.sample(st, key, 5, 4)

    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    states, batches = jax.jit(jax.vmap(one))(keys)
    assert batches["obs"].shape == (3, 5, 4, OBS_DIM)
    for i in range(3):
        _, b = one(keys[i])
        np.testing.assert_array_equal(batches["obs"][i], b["obs"])


def test_memory_vs_naive_ten_seeds():
    m = replay.replay_nbytes(capacity=50_000, obs_dim=23, action_dim=2, history=20, n_seeds=10)
    assert m["naive"] == 10 * 50_000 * (2 * 20 * 23 * 4 + 2 * 4 + 4 + 1)
    assert m["ours"] * 20 <= m["naive"], m
    real = replay.nbytes(replay.init(1000, 23, 2))
    assert real == replay.replay_nbytes(1000, 23, 2, 20, n_seeds=1)["ours"]


def test_bad_settings():
    with pytest.raises(ValueError, match="capacity"):
        replay.init(0, 23, 2)
    with pytest.raises(ValueError, match="extra_slots"):
        replay.init(10, 23, 2, extra_slots=0)
    with pytest.raises(ValueError, match="history"):
        replay.num_valid(replay.init(10, 23, 2), 0)
    state, ep = replay.init(37, OBS_DIM, ACT_DIM), _episode(np.random.default_rng(0), 5)
    for length in (0, T_MAX + 1, -1):  # concrete lengths are checked, not clipped
        with pytest.raises(ValueError, match=rf"length must be in \[1, {T_MAX}\].*got {length}"):
            replay.add_episode(state, *ep[:4], length)
    replay.add_episode(state, *ep[:4], np.int32(5))
