"""Network shapes, the per-row reshape + LSTM, feed-forward memorylessness, tanh-Gaussian."""

import math

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.rl import kernels, networks

B, H, D = 5, 6, 23


def _window(seed=0, b=B, h=H):
    return jax.random.uniform(jax.random.PRNGKey(seed), (b, h, D))


def _init(module, *args):
    return module.init(jax.random.PRNGKey(1), *args)


@pytest.mark.slow
def test_shapes_paper_sizes():
    w = _window()
    bb = networks.Backbone(recurrent=True)
    p = _init(bb, w)
    h = bb.apply(p, w)
    assert h.shape == (B, 64)
    shapes = jax.tree_util.tree_map(jnp.shape, p["params"]["feature_mlp"])
    assert shapes["Dense_0"]["kernel"] == (D, 128) and shapes["Dense_1"]["kernel"] == (128, 64)
    ff = networks.Backbone(recurrent=False)
    assert ff.apply(_init(ff, w), w).shape == (B, 64)
    actor = networks.DeterministicActor()
    pa = _init(actor, h)
    a = actor.apply(pa, h * 100.0)
    assert a.shape == (B, 2) and float(jnp.max(jnp.abs(a))) <= 1.0
    assert jax.tree_util.tree_map(jnp.shape, pa)["params"]["MLP_0"]["Dense_1"]["kernel"] == (400, 300)
    q = networks.TwinQ()
    q1, q2 = q.apply(_init(q, h, a), h, a)
    assert q1.shape == (B,) and q2.shape == (B,)
    assert not np.allclose(q1, q2)  # two independent heads


def test_recurrent_backbone_equals_manual_rowwise_mlp_and_lstm_loop():
    """Feature MLP per row (any reshape mixing rows/batch breaks this), LSTM over the rows
    oldest first, final hidden state out."""
    w = _window(3)
    bb = networks.Backbone(recurrent=True, feature_sizes=(7, 5), lstm_size=4)
    p = _init(bb, w)
    out = bb.apply(p, w)
    mlp = networks.MLP((7, 5))
    cell = nn.OptimizedLSTMCell(4)
    for b in range(B):
        carry = (jnp.zeros((4,)), jnp.zeros((4,)))
        for t in range(H):
            f = mlp.apply({"params": p["params"]["feature_mlp"]}, w[b, t])
            carry, y = cell.apply({"params": p["params"]["lstm"]}, carry, f)
        np.testing.assert_allclose(out[b], y, rtol=1e-5, atol=1e-6)


def test_feedforward_sees_only_last_row_and_recurrent_sees_history():
    w = _window(4)
    w2 = w.at[:, :-1].set(jax.random.uniform(jax.random.PRNGKey(9), (B, H - 1, D)))
    ff = networks.Backbone(recurrent=False)
    pf = _init(ff, w)
    np.testing.assert_array_equal(ff.apply(pf, w), ff.apply(pf, w2))
    np.testing.assert_array_equal(ff.apply(pf, w), ff.apply(pf, w[:, -1:]))  # H = 1 windows
    rec = networks.Backbone(recurrent=True)
    pr = _init(rec, w)
    assert float(jnp.max(jnp.abs(rec.apply(pr, w) - rec.apply(pr, w2)))) > 1e-4


def test_mlp_uses_leaky_relu_hidden_and_linear_output():
    mlp = networks.MLP((3,), out_dim=2)
    x = jax.random.normal(jax.random.PRNGKey(0), (10, 4))
    p = _init(mlp, x)["params"]
    pre = x @ p["Dense_0"]["kernel"] + p["Dense_0"]["bias"]
    assert np.any(pre < 0)
    hid = jnp.where(pre > 0, pre, 0.01 * pre)
    ref = hid @ p["Dense_1"]["kernel"] + p["Dense_1"]["bias"]
    np.testing.assert_allclose(mlp.apply({"params": p}, x), ref, rtol=1e-5, atol=1e-6)


def test_gaussian_actor_log_std_clip():
    actor = networks.GaussianActor(hidden=(8,))
    h = jax.random.normal(jax.random.PRNGKey(0), (64, 16)) * 1e4
    mean, log_std = actor.apply(_init(actor, h), h)
    assert mean.shape == (64, 2) and log_std.shape == (64, 2)
    assert float(log_std.min()) >= math.log(1e-3) - 1e-6 and float(log_std.max()) <= 2.0
    assert float(log_std.min()) < -6.0 and float(log_std.max()) > 1.9  # clip is active


@pytest.mark.parametrize("mean,log_std", [(0.0, 0.0), (1.5, -0.5), (-0.7, 0.3)])
def test_tanh_gaussian_density_integrates_to_one(mean, log_std):
    """p(a) = N(atanh a) / (1 - a^2): without the tanh correction the integral is not 1."""
    a = jnp.linspace(-1.0, 1.0, 400_001)[1:-1].astype(jnp.float64 if jax.config.x64_enabled else jnp.float32)
    u = jnp.arctanh(a)[:, None]
    logp = networks.tanh_gaussian_log_prob(u, jnp.full_like(u, mean), jnp.full_like(u, log_std))
    total = float(jnp.sum(jnp.exp(logp)) * (a[1] - a[0]))
    assert abs(total - 1.0) < 2e-3, total


def test_sample_tanh_gaussian_log_prob_consistent():
    key = jax.random.PRNGKey(0)
    mean = jnp.array([[0.3, -1.0]])
    log_std = jnp.array([[-0.2, 0.5]])
    a, logp = networks.sample_tanh_gaussian(key, mean, log_std)
    assert a.shape == (1, 2) and logp.shape == (1,)
    u = jnp.arctanh(a)
    naive = jnp.sum(
        -0.5 * ((u - mean) / jnp.exp(log_std)) ** 2 - log_std - 0.5 * jnp.log(2 * jnp.pi)
        - jnp.log(1 - jnp.tanh(u) ** 2),
        axis=-1,
    )
    np.testing.assert_allclose(logp, naive, rtol=1e-4, atol=1e-4)


@pytest.mark.slow
@pytest.mark.parametrize("shape", [(64, 64), (64, 256), (256, 64), (3, 5, 7)])
def test_orthogonal_init_equals_jax_orthogonal(shape):
    for seed in range(3):
        key = jax.random.PRNGKey(seed)
        q = np.asarray(networks.orthogonal_init(key, shape), np.float64).reshape(-1, shape[-1])
        ref = np.asarray(jax.nn.initializers.orthogonal()(key, shape), np.float64).reshape(-1, shape[-1])
        np.testing.assert_allclose(q, ref, atol=1e-5)
        gram = q.T @ q if q.shape[0] >= q.shape[1] else q @ q.T
        np.testing.assert_allclose(gram, np.eye(len(gram)), atol=1e-5)


def _primitives(jaxpr) -> set:
    names = set()
    for eqn in jaxpr.eqns:
        names.add(eqn.primitive.name)
        for value in eqn.params.values():
            for sub in value if isinstance(value, (tuple, list)) else (value,):
                inner = getattr(sub, "jaxpr", sub)
                if hasattr(inner, "eqns"):
                    names |= _primitives(inner)
    return names


def test_vmapped_agent_init_uses_no_lapack_qr():
    # jaxlib's batched LAPACK QR deadlocks a 2-core CPU when two run at once (see orthogonal_init).
    from jaxnav.rl import agents

    hp = agents.HParams(algorithm="tao_td3")
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    names = _primitives(jax.make_jaxpr(jax.vmap(lambda k: agents.init(k, hp)))(keys).jaxpr)
    assert not names & LAPACK_QR, names


LAPACK_QR = {"qr", "geqrf", "geqp3", "householder_product"}


def test_primitive_scan_sees_jax_qr():
    # The check above would catch flax's default recurrent init.
    names = _primitives(
        jax.make_jaxpr(lambda k: jax.nn.initializers.orthogonal()(k, (8, 8)))(jax.random.PRNGKey(0)).jaxpr)
    assert names & LAPACK_QR


# ------------------------------------------------------------------ bfloat16 precision
# bf16 has an 8-bit mantissa (relative rounding 2^-9 per input); products accumulate in float32,
# so outputs and gradients agree with float32 to about 1e-2 relative (measured: 3e-3 to 2.6e-2).
BF16_RTOL = 5e-2


def _rel(a, b):
    return float(jnp.linalg.norm(a - b) / (jnp.linalg.norm(b) + 1e-30))


def test_bf16_matmul_and_its_vjp_match_float32():
    kx, kw, kd = jax.random.split(jax.random.PRNGKey(3), 3)
    x, w = jax.random.normal(kx, (7, 33, 50)), jax.random.normal(kw, (50, 20))
    dy = jax.random.normal(kd, (7, 33, 20))
    y, vjp = jax.vjp(kernels.bf16_matmul, x, w)
    y32, vjp32 = jax.vjp(lambda x, w: x @ w, x, w)
    assert y.dtype == jnp.float32 and _rel(y, y32) < BF16_RTOL
    dx, dw = vjp(dy)
    dx32, dw32 = vjp32(dy)
    assert _rel(dx, dx32) < BF16_RTOL
    np.testing.assert_allclose(dw, dw32, rtol=1e-5, atol=1e-4)  # the weight gradient is float32
    # bf16 really rounds: the product differs from float32's (so the check above is not vacuous)
    assert _rel(y, y32) > 1e-4


@pytest.mark.slow
def test_bf16_lstm_matches_flax_lstm_forward_and_gradients():
    """`BF16LSTM` with `lstm_final_state`'s hand-written VJP against flax's OptimizedLSTMCell under
    autodiff, the same parameters: a wrong term in the VJP gives O(1) errors, rounding 1e-2."""
    bb32, bb16 = networks.Backbone(), networks.Backbone(precision="bfloat16")
    window = jax.random.uniform(jax.random.PRNGKey(0), (16, 20, 23))
    params = bb32.init(jax.random.PRNGKey(1), window)
    assert jax.tree.structure(params) == jax.tree.structure(bb16.init(jax.random.PRNGKey(1), window))
    probe = jax.random.normal(jax.random.PRNGKey(2), (16, 64))
    loss = lambda bb: (lambda p, w: jnp.sum(jnp.tanh(bb.apply(p, w)) * probe))
    h32, h16 = bb32.apply(params, window), bb16.apply(params, window)
    assert _rel(h16, h32) < BF16_RTOL and _rel(h16, h32) > 1e-5
    g32 = jax.grad(loss(bb32), argnums=(0, 1))(params, window)
    g16 = jax.grad(loss(bb16), argnums=(0, 1))(params, window)
    errors = jax.tree.map(_rel, g16, g32)
    worst = max(jax.tree.leaves(errors))
    # Rounding compounds through the 20 backward steps and the feature MLP below: the window's
    # gradient and the first feature layer's are the furthest from float32 (measured 6-8%).
    assert worst < 0.15, errors
    lstm = errors[0]["params"]["lstm"]
    assert max(jax.tree.leaves(lstm)) < BF16_RTOL, lstm


@pytest.mark.slow
def test_lstm_vjp_is_exact_in_float32():
    """The hand-written VJP of `lstm_final_state`, multiplying in float32, is autodiff's gradient
    of the same forward pass (flax's cell) to float32 rounding: the math, without bf16's noise."""
    F, D, B, H = 8, 5, 3, 6
    ks = jax.random.split(jax.random.PRNGKey(4), 5)
    seq = jax.random.normal(ks[0], (B, H, D))
    wi, wh = 0.5 * jax.random.normal(ks[1], (D, 4 * F)), 0.5 * jax.random.normal(ks[2], (F, 4 * F))
    b, probe = 0.1 * jax.random.normal(ks[3], (4 * F,)), jax.random.normal(ks[4], (B, F))
    cell = nn.OptimizedLSTMCell(F)
    split = lambda w: dict(zip("ifgo", jnp.split(w, 4, axis=-1)))
    params = {"params": {**{f"i{g}": {"kernel": k} for g, k in split(wi).items()},
                         **{f"h{g}": {"kernel": k, "bias": c}
                            for (g, k), c in zip(split(wh).items(), split(b).values())}}}

    def reference(seq, wi, wh, b):
        p = {"params": {**{f"i{g}": {"kernel": k} for g, k in split(wi).items()},
                        **{f"h{g}": {"kernel": k, "bias": c}
                           for (g, k), c in zip(split(wh).items(), split(b).values())}}}
        carry = (jnp.zeros((B, F)), jnp.zeros((B, F)))
        for t in range(H):
            carry, _ = cell.apply(p, carry, seq[:, t])
        return carry[1]

    assert jax.tree.structure(params) == jax.tree.structure(
        cell.init(jax.random.PRNGKey(0), (jnp.zeros((B, F)),) * 2, seq[:, 0]))
    ours = lambda *a: jnp.sum(kernels.lstm_final_state(*a, jnp.float32) * probe)
    ref = lambda *a: jnp.sum(reference(*a) * probe)
    np.testing.assert_allclose(kernels.lstm_final_state(seq, wi, wh, b, jnp.float32), reference(seq, wi, wh, b),
                               rtol=1e-5, atol=1e-6)
    for g, r in zip(jax.grad(ours, argnums=(0, 1, 2, 3))(seq, wi, wh, b),
                    jax.grad(ref, argnums=(0, 1, 2, 3))(seq, wi, wh, b)):
        np.testing.assert_allclose(g, r, rtol=1e-4, atol=1e-6)


@pytest.mark.slow
def test_bf16_agents_same_init_and_close_gradients():
    from jaxnav.rl.agents import common
    for algo in ("tao_td3", "sac"):
        hp = common.HParams(algorithm=algo)
        hb = hp.replace(precision="bfloat16")
        p32, p16 = common.init_params(jax.random.PRNGKey(0), hp), common.init_params(jax.random.PRNGKey(0), hb)
        assert jax.tree.all(jax.tree.map(lambda a, b: bool((a == b).all()), p32, p16))
        window = jax.random.uniform(jax.random.PRNGKey(1), (32, hp.history, hp.obs_dim))
        u = jax.random.uniform(jax.random.PRNGKey(2), (32, 2), minval=-1, maxval=1)

        def loss(params, hp):
            h = common.critic_features(params["critic"], window, hp)
            q1, q2 = common.q_values(params["critic"], h, u, hp)
            return jnp.mean(q1 ** 2 + q2 ** 2)

        g32, g16 = jax.grad(loss)(p32, hp), jax.grad(loss)(p32, hb)
        assert max(jax.tree.leaves(jax.tree.map(_rel, g16, g32))) < BF16_RTOL


def test_unknown_precision_is_a_clear_error():
    from jaxnav.rl.agents import common
    with pytest.raises(ValueError, match="precision='float16' is unknown; allowed: float32, bfloat16"):
        common.HParams(precision="float16")
    with pytest.raises(ValueError, match="precision"):
        networks.MLP((4,), precision="fp8").init(jax.random.PRNGKey(0), jnp.zeros((1, 3)))
