"""TD3 / TAO-TD3 / SAC: settings, known-value and memory probes, vmap over seeds."""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.rl import agents, replay, tao
from jaxnav.rl.agents import common

# module-level jitted entry points: tests with equal HParams share compilations
INIT = jax.jit(agents.init, static_argnums=1)
UPDATE = jax.jit(agents.update, static_argnums=3)
ACTOR_STEP = jax.jit(agents.td3.actor_step, static_argnums=3)
CRITIC_STEP = jax.jit(agents.td3.critic_step, static_argnums=3)
POLICY = jax.jit(common.policy, static_argnums=2)
SMALL = dict(feature_sizes=(16, 16), lstm_size=16, head_sizes=(32, 32))


def small_hp(**kw):
    base = dict(SMALL, obs_dim=4, history=4, replay_capacity=1000, batch_size=32)
    base.update(kw)
    return agents.HParams(**base)


def fill(hp, key, n_episodes, length, reward, terminated):
    """Buffer of ``n_episodes`` random episodes of constant reward; ``terminated`` on the
    last step or never (truncation)."""
    sizes = (hp.replay_capacity, hp.obs_dim, hp.action_dim, hp.replay_extra_slots)
    return _fill(sizes, key, n_episodes, length, reward, terminated)


@functools.partial(jax.jit, static_argnums=(0, 2, 3, 4, 5))
def _fill(sizes, key, n_episodes, length, reward, terminated):
    capacity, obs_dim, action_dim, extra = sizes

    def body(buf, k):
        ko, ka = jax.random.split(k)
        obs = jax.random.uniform(ko, (length + 1, obs_dim))
        act = jax.random.uniform(ka, (length, action_dim), minval=-1, maxval=1)
        term = (jnp.arange(length) == length - 1) & terminated
        buf = replay.add_episode(buf, obs, act, jnp.full((length,), reward), term, length)
        return buf, None

    buf0 = replay.init(capacity, obs_dim, action_dim, extra)
    return jax.lax.scan(body, buf0, jax.random.split(key, n_episodes))[0]


def train_on_buffer(hp, buf, key, n_updates):
    def body(state, k):
        state, m = agents.update(state, buf, k, hp)
        return state, m["critic_loss"]

    k0, k1 = jax.random.split(key)
    return jax.lax.scan(body, INIT(k0, hp), jax.random.split(k1, n_updates))


def q_on_random(hp, state, key, n=256):
    kw, ka = jax.random.split(key)
    win = jax.random.uniform(kw, (n, hp.replay_history, hp.obs_dim))
    act = jax.random.uniform(ka, (n, hp.action_dim), minval=-1, maxval=1)
    critic = state.params["critic"]
    return common.q_values(critic, common.critic_features(critic, win, hp), act, hp)


# ---------------------------------------------------------------- settings


def test_paper_defaults():
    hp = agents.HParams()
    assert (hp.algorithm, hp.backbone, hp.history, hp.batch_size) == ("tao_td3", "shared", 20, 64)
    assert (hp.actor_lr, hp.critic_lr, hp.alpha_lr, hp.weight_decay) == (1e-4, 1e-4, 1e-4, 0.01)
    assert (hp.replay_capacity, hp.critic_updates, hp.actor_updates, hp.policy_delay) == (
        50_000, 10, 5, 2)
    assert (hp.gamma, hp.tau, hp.max_episode_steps) == (0.99, 0.005, 300)
    assert (hp.exploration_std, hp.exploration_clip) == (0.15, 0.5)
    assert (hp.target_noise_std, hp.target_noise_clip) == (0.2, 0.5)
    assert hp.target_entropy_value == -2.0 and hp.log_std_min == math.log(1e-3)
    assert (hp.feature_sizes, hp.lstm_size, hp.head_sizes) == ((128, 64), 64, (400, 300))
    assert hp.replay_history == 20 and agents.HParams(algorithm="td3").replay_history == 1
    assert agents.HParams(algorithm="td3_stacked").replay_history == 20
    assert agents.PAPER_ALGORITHMS == ("tao_td3", "td3", "sac")  # `--algo all`, eval.py's default
    assert set(agents.ALGORITHMS) - set(agents.PAPER_ALGORITHMS) == {"td3_stacked"}
    # The continuous settings are the pytree's leaves (sweeps trace them); the rest is structure.
    names = [str(k[0]) for k, _ in jax.tree_util.tree_flatten_with_path(hp)[0]]
    assert names == [f".{n}" for n in agents.TUNABLE if n != "target_entropy"]  # None: no leaf


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(algorithm="ppo"), "algorithm"),
        (dict(backbone="tied"), "backbone"),
        (dict(history=0), "history"),
        (dict(batch_size=0), "batch_size"),
        (dict(critic_updates=-1), "critic_updates"),
        (dict(actor_updates=0), "actor_updates"),
        (dict(critic_updates=10, actor_updates=3), "multiple"),
        (dict(batch_size=128, replay_capacity=100), "batch_size"),
        (dict(gamma=0.0), "gamma"),
        (dict(gamma=1.5), "gamma"),
        (dict(tau=0.0), "tau"),
        (dict(actor_lr=-1e-4), "actor_lr"),
        (dict(feature_sizes=(128, 0)), "feature_sizes"),
        (dict(log_std_min=3.0), "log_std_max"),
    ],
)
def test_bad_settings_raise(kw, match):
    with pytest.raises(ValueError, match=match):
        agents.HParams(**kw)
    with pytest.raises(ValueError, match=match):  # also through replace()
        agents.HParams().replace(**kw)


def test_gamma_one_allowed():
    assert agents.HParams(gamma=1.0).gamma == 1.0


# ---------------------------------------------------------------- probes


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["td3", "sac"])
def test_known_value_terminal_after_one_step(algorithm):
    """Reward 1 and termination after one step: Q = 1 for every (o, u)."""
    hp = small_hp(algorithm=algorithm, actor_lr=1e-3, critic_lr=1e-3)
    buf = fill(hp, jax.random.PRNGKey(0), 200, 1, 1.0, True)
    state, losses = jax.jit(train_on_buffer, static_argnums=(0, 3))(
        hp, buf, jax.random.PRNGKey(1), 100)
    for q in q_on_random(hp, state, jax.random.PRNGKey(2)):
        err = jnp.abs(q - 1.0)
        assert float(err.mean()) < 0.05 and float(err.max()) < 0.2, (err.mean(), err.max())
    assert float(losses[-1]) < 1e-3 < float(losses[0])


def test_truncation_keeps_bootstrap():
    """Reward 1 forever, episodes cut by truncation only: Q = 1 / (1 - gamma) = 2 at gamma 0.5
    (cutting the bootstrap at the timeout would give 1, 1.5, 1.75 at steps 2, 1, 0 of these
    3-step episodes, ~1.4 on average over indistinguishable random observations)."""
    hp = small_hp(algorithm="td3", actor_lr=1e-3, critic_lr=1e-3, gamma=0.5, tau=0.2)
    buf = fill(hp, jax.random.PRNGKey(0), 200, 3, 1.0, False)
    state, _ = jax.jit(train_on_buffer, static_argnums=(0, 3))(hp, buf, jax.random.PRNGKey(1), 100)
    for q in q_on_random(hp, state, jax.random.PRNGKey(2)):
        err = jnp.abs(q - 2.0)
        assert float(err.mean()) < 0.06 and float(err.max()) < 0.25, (err.mean(), err.max())


# Memory probe: a cue bit is shown only at step 0; steps 1.. show zeros in the cue column.
# At the last step (k = 5) the reward is a0 * (2 cue - 1): only an agent that remembers the cue
# can score above 0. A window of H = 8 still holds o_0 at k = 5; the current observation does not.
CUE_T, CUE_D = 6, 3


def _cue_obs(k, cue):
    return jnp.array([jnp.where(k == 0, cue, 0.0), k / (CUE_T - 1), 1.0], jnp.float32)


def _cue_train(hp, n_episodes, key):
    def episode(carry, key):
        state, buf = carry
        k_cue, k_act, k_upd = jax.random.split(key, 3)
        cue = jax.random.bernoulli(k_cue).astype(jnp.float32)
        o0 = _cue_obs(0, cue)

        def step(window, inp):
            k, kk = inp
            a = agents.act(state.params, window, kk, True, hp)
            r = jnp.where(k == CUE_T - 1, a[0] * (2 * cue - 1), 0.0)
            o = _cue_obs(k + 1, cue)
            return tao.push_window(window, o), (o, a, r)

        steps = (jnp.arange(CUE_T), jax.random.split(k_act, CUE_T))
        _, (obs, acts, rews) = jax.lax.scan(step, tao.init_window(o0, hp.history), steps)
        obs = jnp.concatenate([o0[None], obs])
        term = jnp.arange(CUE_T) == CUE_T - 1
        buf = replay.add_episode(buf, obs, acts, rews, term, CUE_T)
        state, _ = agents.maybe_update(state, buf, k_upd, hp)
        return (state, buf), None

    k0, k1 = jax.random.split(key)
    carry = (INIT(k0, hp), agents.init_replay(hp))
    (state, _), _ = jax.lax.scan(episode, carry, jax.random.split(k1, n_episodes))
    return state


def _cue_score(hp, state):
    """Mean last-step reward of the deterministic policy over both cues (max 1, chance 0)."""
    out = []
    for cue in (0.0, 1.0):
        w = tao.init_window(_cue_obs(0, cue), hp.history)
        for k in range(1, CUE_T):
            w = tao.push_window(w, _cue_obs(k, cue))
        out.append(float(agents.act(state.params, w, jax.random.PRNGKey(0), False, hp)[0]) * (2 * cue - 1))
    return float(np.mean(out))


@pytest.mark.slow
@pytest.mark.parametrize("algorithm,learns", [("tao_td3", True), ("td3", False), ("td3_stacked", True)])
def test_memory_probe(algorithm, learns):
    hp = agents.HParams(algorithm=algorithm, obs_dim=CUE_D, history=8, replay_capacity=2000,
                        batch_size=32, actor_lr=1e-3, critic_lr=1e-3, **SMALL)
    state = jax.jit(_cue_train, static_argnums=(0, 1))(hp, 200, jax.random.PRNGKey(0))
    score = _cue_score(hp, state)
    if learns:
        assert score > 0.9, score
    else:
        assert score < 0.2, score


# ---------------------------------------------------------------- mechanics


def _tree_close(a, b, tol=1e-6):
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=tol, atol=tol)


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["tao_td3", "sac"])
def test_vmap_over_seeds_equals_single_seeds(algorithm):
    with jax.default_matmul_precision("highest"):  # no TF32 on GPUs
        _vmap_equals_single(algorithm)


def _vmap_equals_single(algorithm):
    hp = small_hp(algorithm=algorithm)
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    states = jax.jit(jax.vmap(agents.init, in_axes=(0, None)), static_argnums=1)(keys, hp)
    bufs = jax.vmap(lambda k: fill(hp, k, 12, 7, 1.0, True))(keys)
    upd_keys = jax.random.split(jax.random.PRNGKey(1), 3)
    v_states, v_metrics = jax.jit(jax.vmap(agents.update, in_axes=(0, 0, 0, None)), static_argnums=3)(
        states, bufs, upd_keys, hp)
    for i in range(3):
        take = lambda t: jax.tree_util.tree_map(lambda x: x[i], t)
        single = INIT(keys[i], hp)
        _tree_close(take(states), single, 0)
        s_state, s_metrics = UPDATE(single, take(bufs), upd_keys[i], hp)
        _tree_close(take(v_states), s_state)
        _tree_close(take(v_metrics), s_metrics)
    # the seeds really differ
    assert not np.allclose(v_metrics["critic_loss"][0], v_metrics["critic_loss"][1])


@pytest.mark.slow
def test_update_schedule_soft_update_and_gating():
    hp = small_hp(algorithm="tao_td3")
    state = INIT(jax.random.PRNGKey(0), hp)
    empty = agents.init_replay(hp)
    buf = fill(hp, jax.random.PRNGKey(2), 10, 5, 1.0, True)
    assert not bool(agents.can_update(empty, hp)) and bool(agents.can_update(buf, hp))
    maybe = jax.jit(agents.maybe_update, static_argnums=3)
    same, m = maybe(state, empty, jax.random.PRNGKey(1), hp)
    _tree_close(same, state, 0)
    assert set(m) == {"critic_loss", "q_mean", "target_mean", "actor_loss"}
    assert all(float(v) == 0.0 for v in m.values())
    new, m = maybe(state, buf, jax.random.PRNGKey(1), hp)
    assert (int(new.critic_steps), int(new.actor_steps)) == (10, 5)  # 10 critic, 5 actor
    assert all(np.isfinite(float(v)) and float(v) != 0.0 for v in m.values())
    # each actor step moves every target by tau towards the online nets
    batch = replay.sample(buf, jax.random.PRNGKey(3), hp.batch_size, hp.history)
    stepped, _ = ACTOR_STEP(new, batch, jax.random.PRNGKey(4), hp)
    tau = hp.tau
    expect = jax.tree_util.tree_map(
        lambda t, o: (1 - tau) * t + tau * o, new.target_params,
        {"critic": stepped.params["critic"], "actor": stepped.params["actor"]})
    _tree_close(stepped.target_params, expect, 1e-6)
    assert not np.allclose(jax.tree_util.tree_leaves(stepped.target_params)[0],
                           jax.tree_util.tree_leaves(new.target_params)[0])


@pytest.mark.parametrize("backbone", ["shared", "separate"])
def test_backbone_sharing_gradient_flow(backbone):
    hp = small_hp(algorithm="tao_td3", backbone=backbone)
    state = INIT(jax.random.PRNGKey(0), hp)
    assert ("backbone" in state.params["actor"]) == (backbone == "separate")
    buf = fill(hp, jax.random.PRNGKey(2), 10, 5, 1.0, True)
    batch = replay.sample(buf, jax.random.PRNGKey(3), hp.batch_size, hp.history)
    after_actor, _ = ACTOR_STEP(state, batch, jax.random.PRNGKey(4), hp)
    _tree_close(after_actor.params["critic"], state.params["critic"], 0)  # actor loss: no critic grads
    if backbone == "separate":
        moved = jax.tree_util.tree_map(lambda a, b: float(jnp.max(jnp.abs(a - b))),
                                       after_actor.params["actor"]["backbone"],
                                       state.params["actor"]["backbone"])
        assert max(jax.tree_util.tree_leaves(moved)) > 0
    after_critic, _ = CRITIC_STEP(state, batch, jax.random.PRNGKey(4), hp)
    _tree_close(after_critic.params["actor"], state.params["actor"], 0)
    # shared: the critic step changes the backbone the actor reads
    moved = float(jnp.max(jnp.abs(POLICY(after_critic.params, batch["obs"], hp)
                                  - POLICY(state.params, batch["obs"], hp))))
    assert (moved > 0) == (backbone == "shared")


@pytest.mark.parametrize("noise_clip", [0.3, 1.5])  # noise clip active / action clip active
def test_td3_target_clipped_double_q_and_cut(noise_clip):
    hp = small_hp(algorithm="td3", gamma=0.9, target_noise_std=2.0, target_noise_clip=noise_clip)
    state = INIT(jax.random.PRNGKey(0), hp)
    buf = fill(hp, jax.random.PRNGKey(2), 10, 5, 1.0, True)
    batch = replay.sample(buf, jax.random.PRNGKey(3), hp.batch_size, 1)
    key = jax.random.PRNGKey(5)
    y = jax.jit(agents.td3.td3_target, static_argnums=3)(state.target_params, batch, key, hp)
    tp = state.target_params
    a = common.policy(tp, batch["next_obs"], hp)
    eps = jnp.clip(2.0 * jax.random.normal(key, a.shape), -noise_clip, noise_clip)
    h = common.critic_features(tp["critic"], batch["next_obs"], hp)
    q1, q2 = common.q_values(tp["critic"], h, jnp.clip(a + eps, -1, 1), hp)
    ref = batch["reward"] + 0.9 * (1 - batch["terminated"]) * jnp.minimum(q1, q2)
    np.testing.assert_allclose(y, ref, rtol=1e-6, atol=1e-6)
    assert 0 < float(batch["terminated"].mean()) < 1


def test_sac_soft_target_and_temperature_step():
    hp = small_hp(algorithm="sac", gamma=0.9)
    state = INIT(jax.random.PRNGKey(0), hp)
    state = state.replace(params={**state.params, "log_alpha": jnp.asarray(-0.5)})
    buf = fill(hp, jax.random.PRNGKey(2), 10, 5, 1.0, True)
    batch = replay.sample(buf, jax.random.PRNGKey(3), hp.batch_size, 1)
    key = jax.random.PRNGKey(5)
    y = jax.jit(agents.sac.sac_target, static_argnums=4)(state.params, state.target_params, batch, key, hp)
    mean, log_std = common.policy(state.params, batch["next_obs"], hp)  # online actor
    u = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape)
    logp = jnp.sum(-0.5 * ((u - mean) / jnp.exp(log_std)) ** 2 - log_std - 0.5 * jnp.log(2 * jnp.pi)
                   - jnp.log(1 - jnp.tanh(u) ** 2), axis=-1)
    tc = state.target_params["critic"]
    q1, q2 = common.q_values(tc, common.critic_features(tc, batch["next_obs"], hp), jnp.tanh(u), hp)
    soft = jnp.minimum(q1, q2) - jnp.exp(-0.5) * logp
    ref = batch["reward"] + 0.9 * (1 - batch["terminated"]) * soft
    np.testing.assert_allclose(y, ref, rtol=1e-4, atol=1e-4)
    # temperature: the initial policy's entropy is far above the target -2, so alpha falls
    stepped, m = jax.jit(agents.sac.actor_step, static_argnums=3)(state, batch, key, hp)
    assert float(m["entropy"]) > -2.0
    assert float(stepped.params["log_alpha"]) < -0.5
    np.testing.assert_allclose(float(m["alpha"]), np.exp(float(stepped.params["log_alpha"])), rtol=1e-6)
    assert "actor" not in stepped.target_params


@pytest.mark.parametrize("algorithm", ["tao_td3", "td3", "sac", "td3_stacked"])
def test_act(algorithm):
    hp = small_hp(algorithm=algorithm, exploration_std=0.15)
    state = INIT(jax.random.PRNGKey(0), hp)
    window = jax.random.uniform(jax.random.PRNGKey(1), (hp.history, hp.obs_dim))
    keys = jax.random.split(jax.random.PRNGKey(2), 4000)
    act = jax.jit(jax.vmap(agents.act, in_axes=(None, None, 0, None, None)), static_argnums=(3, 4))
    explore = act(state.params, window, keys, True, hp)
    det = act(state.params, window, keys, False, hp)
    assert explore.shape == (4000, 2)
    assert float(jnp.max(jnp.abs(explore))) <= 1.0 and float(jnp.max(jnp.abs(det))) <= 1.0
    np.testing.assert_array_equal(det, jnp.broadcast_to(det[0], det.shape))  # deterministic
    if algorithm == "sac":
        mean, log_std = common.policy(state.params, window[None], hp)
        np.testing.assert_allclose(det[0], jnp.tanh(mean[0]), rtol=1e-6)
        u = np.arctanh(np.clip(np.asarray(explore), -1 + 1e-6, 1 - 1e-6))
        np.testing.assert_allclose(u.std(0), np.exp(log_std[0]), rtol=0.1)
    else:
        np.testing.assert_allclose(det[0], common.policy(state.params, window[None], hp)[0], rtol=1e-6)
        noise = np.asarray(explore - det)
        assert np.abs(noise).max() <= 0.5 + 1e-6
        np.testing.assert_allclose(noise.std(0), 0.15, rtol=0.08)
        # traced explore flag works too
        traced = jax.jit(lambda e: agents.act(state.params, window, keys[0], e, hp))
        np.testing.assert_allclose(traced(True), explore[0], rtol=1e-6)
    # TD3 and SAC read only the last row; the agents with memory read the oldest too
    older = window.at[0].set(1.0 - window[0])
    moved = agents.act(state.params, older, keys[0], False, hp)
    if algorithm in ("td3", "sac"):
        last = agents.act(state.params, window[-1:], keys[0], False, hp)
        np.testing.assert_allclose(last, det[0], rtol=1e-6)
        np.testing.assert_array_equal(moved, det[0])
    else:
        assert float(jnp.max(jnp.abs(moved - det[0]))) > 1e-5


@pytest.mark.parametrize("algorithm,backbone,precision", [
    ("tao_td3", "shared", "float32"), ("tao_td3", "separate", "float32"), ("td3", "shared", "float32"),
    ("sac", "separate", "float32"), ("tao_td3", "shared", "bfloat16"), ("td3_stacked", "shared", "float32")])
@pytest.mark.slow
def test_window_policy_acts_as_the_networks_on_observation_windows(algorithm, backbone, precision):
    # The reference is the update path's forward (flax's Backbone on whole observation windows,
    # common.policy), which shares no code with the rows. Stepped through a 30-observation stream
    # for 3 seeds (vmapped, as in training) and for 64 streams of one seed (as evaluation's slots),
    # compiled at full optimisation as train.py and eval.py compile: float32 must agree bit for
    # bit, or the committed runs would no longer replay; bf16 rounds its products in another order.
    hp = agents.HParams(algorithm=algorithm, backbone=backbone, precision=precision)
    full = {"xla_backend_optimization_level": 3}
    params = jax.vmap(lambda k: agents.init(k, hp).params)(jax.random.split(jax.random.PRNGKey(0), 3))
    leaves, tree = jax.tree.flatten(params)  # biases start at zero, where some orders of addition agree
    noise = jax.random.split(jax.random.PRNGKey(3), len(leaves))
    params = tree.unflatten([x + 0.05 * jax.random.normal(k, x.shape) for x, k in zip(leaves, noise)])
    stream = jax.random.uniform(jax.random.PRNGKey(1), (3, 30, hp.obs_dim), maxval=2.0)

    def stepwise(p, obs):
        pi = agents.window_policy(p, False, hp)
        rows = tao.init_window(pi.row(obs[0]), hp.history)

        def body(rows, o):
            rows = tao.push_window(rows, pi.row(o))
            return rows, pi.act(rows, jax.random.PRNGKey(2))
        return jax.lax.scan(body, rows, obs[1:])[1]

    def reference(p, obs):
        def body(window, o):
            window = tao.push_window(window, o)
            out = common.policy(p, window[None], hp)
            return window, (jnp.tanh(out[0]) if hp.is_sac else out)[0]
        return jax.lax.scan(body, tao.init_window(obs[0], hp.history), obs[1:])[1]

    one = jax.tree.map(lambda a: a[0], params)
    got = [jax.jit(jax.vmap(stepwise), compiler_options=full)(params, stream),
           jax.jit(jax.vmap(stepwise, (None, 0)), compiler_options=full)(one, jnp.tile(stream, (22, 1, 1))[:64])]
    want = [jax.jit(jax.vmap(reference), compiler_options=full)(params, stream),
            jax.jit(jax.vmap(reference, (None, 0)), compiler_options=full)(one, jnp.tile(stream, (22, 1, 1))[:64])]
    for g, w in zip(got, want):
        assert np.abs(np.asarray(w)).max() > 0.01  # actions, not zeros
        if precision == "float32":
            np.testing.assert_array_equal(np.asarray(g), np.asarray(w))
        else:
            np.testing.assert_allclose(np.asarray(g), np.asarray(w), atol=0.03)
    # the stateless act on a window of observations computes the same rows
    window = tao.push_window(tao.init_window(stream[0, 0], hp.history), stream[0, 1])
    act = jax.jit(lambda w: agents.act(one, w, jax.random.PRNGKey(2), False, hp), compiler_options=full)
    np.testing.assert_allclose(np.asarray(act(window)), np.asarray(got[0][0, 0]), rtol=0,
                               atol=0 if precision == "float32" else 1e-6)
