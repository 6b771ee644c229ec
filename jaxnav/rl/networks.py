"""Actor-critic networks of Fig. 2 (flax.linen), LeakyReLU in every hidden layer.

Every network input is a window ``(B, H, obs_dim)``, oldest row first (``jaxnav.rl.tao``).

* ``Backbone(recurrent=True)`` (TAO-TD3): the per-row feature MLP 128-64 runs on the
  ``(B*H, obs_dim)`` reshape (the paper's Implementation Detail), is reshaped back to
  ``(B, H, 64)`` and fed to a single-layer LSTM (hidden 64); the LSTM's final hidden state is
  the feature ``h`` ``(B, 64)``.
* ``Backbone(recurrent=False)`` (TD3, SAC baselines): the same 128-64 feature MLP on the
  **last row** of the window (the current observation), no LSTM. Any ``H >= 1`` works; the
  replay samples feed-forward batches with ``H = 1`` so nothing older is gathered.
* ``Backbone(recurrent=False, stacked=True)`` (the stacked-window TD3, ours: memory without
  recurrence): the same feature MLP on the whole window flattened, ``(B, H * obs_dim)``, oldest
  row first; its first layer is the only one whose size depends on ``H``.
* ``DeterministicActor``: MLP 400-300 on ``h``, then ``tanh`` -> ``(B, action_dim)``.
* ``GaussianActor`` (SAC): MLP 400-300 -> mean and log-std ``(B, action_dim)`` each, log-std
  clipped to ``[log 1e-3, 2]``; actions are ``tanh`` of a Gaussian sample, see
  ``sample_tanh_gaussian``.
* ``TwinQ``: two independent MLPs 400-300 on ``[h, u]`` -> ``(B,)`` each.

Precision (``precision`` on every module, ``HParams.precision``): ``"float32"`` is plain flax
(``nn.Dense``, ``nn.OptimizedLSTMCell``). ``"bfloat16"`` multiplies bf16 inputs with float32
accumulation (``jaxnav.rl.kernels``) in the forward products and the input-gradient products, where
this CPU's bf16 units are faster; parameters, activations, gate arithmetic and the weight
gradients stay float32. The parameter tree is the same in both precisions, so a policy trained in
one acts in the other.

Backbone sharing (which params feed which head) is handled in ``jaxnav.rl.agents.common``.
"""

from __future__ import annotations

import math
from typing import Callable, Optional, Sequence, Tuple

import flax.linen as nn
import jax
import jax.numpy as jnp

from jaxnav.rl import kernels

LOG_STD_MIN = math.log(1e-3)
LOG_STD_MAX = 2.0
PRECISIONS = ("float32", "bfloat16")


def check_precision(precision: str) -> str:
    if precision not in PRECISIONS:
        raise ValueError(f"precision={precision!r} is unknown; allowed: {', '.join(PRECISIONS)}")
    return precision


def dense(width: int, precision: str = "float32", **kwargs) -> nn.Dense:
    """``nn.Dense`` (float32), or the same layer and parameters multiplying in bf16."""
    hook = kernels.bf16_dot_general if check_precision(precision) == "bfloat16" else None
    return nn.Dense(width, dot_general=hook, **kwargs)


def orthogonal_init(key: jax.Array, shape: Sequence[int], dtype=jnp.float32) -> jax.Array:
    """The same Haar-random orthogonal matrix as ``jax.nn.initializers.orthogonal()`` (flax's LSTM
    recurrent init), by Gram-Schmidt instead of LAPACK QR.

    Why: under ``jax.vmap(agents.init)`` the QR becomes jaxlib's batched LAPACK kernel, which
    waits on the CPU thread pool it runs in; with two cores and two such kernels in flight the
    process deadlocks (all threads in futex waits, seen with jax 0.10.2). Gram-Schmidt is a
    handful of matmuls, so a vmapped init is plain XLA. Classical Gram-Schmidt applied twice is
    orthogonal to float32 precision and, like QR with ``sign(diag R)`` fixed, unique.

    ``shape``: ``(..., n_cols)``; columns are orthonormal if ``prod(shape[:-1]) >= n_cols``, else rows.
    """
    n_rows, n_cols = math.prod(shape[:-1]), shape[-1]
    tall, short = max(n_rows, n_cols), min(n_rows, n_cols)
    z = jax.random.normal(key, (tall, short), dtype)
    index = jnp.arange(short)

    def column(j, q):
        v = jax.lax.dynamic_index_in_dim(z, j, axis=1, keepdims=False)
        for _ in range(2):  # "twice is enough" (Kahan-Parlett) restores orthogonality
            v = v - q @ jnp.where(index < j, q.T @ v, 0.0)
        return jax.lax.dynamic_update_index_in_dim(q, v / jnp.linalg.norm(v), j, axis=1)

    q = jax.lax.fori_loop(0, short, column, jnp.zeros_like(z))
    return (q.T if n_rows < n_cols else q).reshape(shape)


class MLP(nn.Module):
    """Dense layers with LeakyReLU after each hidden layer; optional linear output layer.

    ``(..., in) -> (..., hidden[-1])`` if ``out_dim is None`` else ``(..., out_dim)``.
    """

    hidden: Sequence[int]
    out_dim: Optional[int] = None
    negative_slope: float = 0.01
    precision: str = "float32"

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for i, width in enumerate(self.hidden):
            x = nn.leaky_relu(dense(width, self.precision, name=f"Dense_{i}")(x), self.negative_slope)
        if self.out_dim is not None:
            x = dense(self.out_dim, self.precision, name=f"Dense_{len(self.hidden)}")(x)
        return x


class _GateKernel(nn.Module):
    """One gate's parameters, named and initialised as in ``nn.OptimizedLSTMCell``."""

    features: int
    use_bias: bool
    kernel_init: Callable[..., jax.Array]  # flax initializer: (key, shape, dtype) -> array

    @nn.compact
    def __call__(self, in_dim: int):
        kernel = self.param("kernel", self.kernel_init, (in_dim, self.features))
        return kernel, (self.param("bias", nn.initializers.zeros_init(), (self.features,)) if self.use_bias else None)


class BF16LSTM(nn.Module):
    """``nn.RNN(nn.OptimizedLSTMCell)`` from a zero carry, same parameters, multiplying in bf16:
    ``seq (B, H, F) -> final hidden state (B, features)``.

    The input projection of all H rows is one product before the loop (it does not depend on
    the carry); the loop multiplies only the carry by the recurrent kernel. Gates in float32;
    the backward pass is ``kernels.lstm_final_state``'s."""

    features: int

    @nn.compact
    def __call__(self, seq: jax.Array) -> jax.Array:
        gates = "ifgo"  # OptimizedLSTMCell's order in its fused kernel
        wi = jnp.concatenate([
            _GateKernel(self.features, False, nn.initializers.lecun_normal(), name=f"i{g}")(seq.shape[-1])[0]
            for g in gates], axis=-1)
        wh, bh = zip(*(_GateKernel(self.features, True, orthogonal_init, name=f"h{g}")(self.features) for g in gates))
        wh, bh = jnp.concatenate(wh, axis=-1), jnp.concatenate(bh, axis=-1)
        return kernels.lstm_final_state(seq, wi, wh, bh)


class Backbone(nn.Module):
    """Feature extractor: window ``(B, H, obs_dim)`` -> feature ``h`` ``(B, F)``.

    ``F = lstm_size`` if ``recurrent`` else ``feature_sizes[-1]``. ``stacked`` (feed-forward
    only): the feature MLP reads the flattened window ``(B, H * obs_dim)`` instead of its last row.
    """

    recurrent: bool = True
    feature_sizes: Sequence[int] = (128, 64)
    lstm_size: int = 64
    negative_slope: float = 0.01
    precision: str = "float32"
    stacked: bool = False

    @nn.compact
    def __call__(self, window: jax.Array) -> jax.Array:
        if window.ndim != 3:
            raise ValueError(f"window must be (B, H, obs_dim), got shape {window.shape}")
        if self.recurrent and self.stacked:
            raise ValueError("a Backbone is recurrent or stacked, not both")
        mlp = MLP(self.feature_sizes, None, self.negative_slope, self.precision, name="feature_mlp")
        if self.stacked:
            return mlp(window.reshape(window.shape[0], -1))  # (B, H * obs_dim), oldest row first
        if not self.recurrent:
            return mlp(window[:, -1, :])  # current observation only
        b, h, d = window.shape
        rows = mlp(window.reshape(b * h, d))  # per-row features on the (B*H, obs_dim) reshape
        seq = rows.reshape(b, h, rows.shape[-1])  # (B, H, feature)
        if self.precision == "bfloat16":
            return BF16LSTM(self.lstm_size, name="lstm")(seq)
        cell = nn.OptimizedLSTMCell(self.lstm_size, recurrent_kernel_init=orthogonal_init, name="lstm")
        outputs = nn.RNN(cell)(seq)  # (B, H, lstm_size), zero initial carry
        return outputs[:, -1, :]  # final hidden state


def lstm_kernels(lstm_params: dict) -> Tuple[jax.Array, jax.Array, jax.Array]:
    """The LSTM's parameters (``nn.OptimizedLSTMCell``'s names, also ``BF16LSTM``'s) as its fused
    kernels ``wi (D, 4F)``, ``wh (F, 4F)`` and bias ``b (4F,)``, gates in the order i, f, g, o."""
    wi = jnp.concatenate([lstm_params[f"i{g}"]["kernel"] for g in "ifgo"], axis=-1)
    wh = jnp.concatenate([lstm_params[f"h{g}"]["kernel"] for g in "ifgo"], axis=-1)
    b = jnp.concatenate([lstm_params[f"h{g}"]["bias"] for g in "ifgo"], axis=-1)
    return wi, wh, b


# Acting one step at a time. A window's rows enter the backbone independently up to the LSTM's
# input projection, so a policy that keeps those projections as its window (``tao.WindowPolicy``)
# computes each observation's share once, when it arrives, instead of at each of the H actions
# whose window holds it; an action is then the H recurrent steps and the head.


def backbone_row(backbone: Backbone, variables: dict, obs: jax.Array) -> jax.Array:
    """One observation ``(obs_dim,)`` -> its row of the acting window: the observation itself for
    a feed-forward backbone (stacked or not); for the recurrent one, the LSTM's input projection of its features
    ``(4 * lstm_size,)`` (in bf16, with the bias folded in, as ``BF16LSTM`` does)."""
    if not backbone.recurrent:
        return obs
    p = variables["params"]
    mlp = MLP(backbone.feature_sizes, None, backbone.negative_slope, backbone.precision)
    feature = mlp.apply({"params": p["feature_mlp"]}, obs[None])  # (1, feature), as a window row
    wi, _, b = lstm_kernels(p["lstm"])
    if backbone.precision == "bfloat16":
        return (kernels.bf16_dot(feature, wi.astype(jnp.bfloat16)) + b)[0]
    return jnp.dot(feature, wi)[0]


def backbone_from_rows(backbone: Backbone, variables: dict, rows: jax.Array) -> jax.Array:
    """``rows (B, H, row)`` of ``backbone_row`` -> the feature ``h (B, F)``; equal to
    ``backbone.apply(variables, window)`` on the windows the rows came from (in float32, bit for
    bit: the same products and flax's order of additions, tested)."""
    if not backbone.recurrent:
        return backbone.apply(variables, rows)
    _, wh, b = lstm_kernels(variables["params"]["lstm"])
    if backbone.precision == "bfloat16":
        wh_bf16 = wh.astype(jnp.bfloat16)
        pre = lambda h, zx: zx + kernels.bf16_dot(h, wh_bf16)
    else:
        pre = lambda h, zx: (jnp.dot(h, wh) + b) + zx  # nn.OptimizedLSTMCell: (h Wh + b) + x Wi

    def step(carry, zx):
        c, h = carry
        c, h, _ = kernels.lstm_cell(pre(h, zx), c)
        return (c, h), None

    zero = jnp.zeros(rows.shape[:1] + wh.shape[:1], jnp.float32)
    # unrolled: faster than unroll=1 or 4 in `bench/train_profile.py --rollout-only`
    # (2026-12-14, e21ea36, 2-core AVX-512 Xeon)
    (_, h), _ = jax.lax.scan(step, (zero, zero), jnp.swapaxes(rows, 0, 1), unroll=True)
    return h


class DeterministicActor(nn.Module):
    """``h (B, F) -> tanh(MLP(h)) (B, action_dim)`` in ``[-1, 1]``."""

    hidden: Sequence[int] = (400, 300)
    action_dim: int = 2
    negative_slope: float = 0.01
    precision: str = "float32"

    @nn.compact
    def __call__(self, h: jax.Array) -> jax.Array:
        return jnp.tanh(MLP(self.hidden, self.action_dim, self.negative_slope, self.precision, name="MLP_0")(h))


class GaussianActor(nn.Module):
    """``h (B, F) -> (mean (B, A), log_std (B, A))``, log_std clipped to the given range."""

    hidden: Sequence[int] = (400, 300)
    action_dim: int = 2
    negative_slope: float = 0.01
    log_std_min: float = LOG_STD_MIN
    log_std_max: float = LOG_STD_MAX
    precision: str = "float32"

    @nn.compact
    def __call__(self, h: jax.Array) -> Tuple[jax.Array, jax.Array]:
        out = MLP(self.hidden, 2 * self.action_dim, self.negative_slope, self.precision, name="MLP_0")(h)
        mean, log_std = jnp.split(out, 2, axis=-1)
        return mean, jnp.clip(log_std, self.log_std_min, self.log_std_max)


class TwinQ(nn.Module):
    """``(h (B, F), u (B, A)) -> (q1 (B,), q2 (B,))`` from two independent MLPs."""

    hidden: Sequence[int] = (400, 300)
    negative_slope: float = 0.01
    precision: str = "float32"

    @nn.compact
    def __call__(self, h: jax.Array, u: jax.Array) -> Tuple[jax.Array, jax.Array]:
        x = jnp.concatenate([h, u], axis=-1)
        q1 = MLP(self.hidden, 1, self.negative_slope, self.precision, name="q1")(x)[..., 0]
        q2 = MLP(self.hidden, 1, self.negative_slope, self.precision, name="q2")(x)[..., 0]
        return q1, q2


def gaussian_log_prob(u: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """Log-density of a diagonal Gaussian, summed over the last axis."""
    z = (u - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z**2 - log_std - 0.5 * math.log(2.0 * math.pi), axis=-1)


def tanh_log_det_jacobian(u: jax.Array) -> jax.Array:
    """``sum log(1 - tanh(u)^2)`` over the last axis, computed stably as
    ``2 (log 2 - u - softplus(-2u))``."""
    return jnp.sum(2.0 * (math.log(2.0) - u - jax.nn.softplus(-2.0 * u)), axis=-1)


def tanh_gaussian_log_prob(u: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """Log-density of ``a = tanh(u)`` with ``u ~ N(mean, std)``, given the pre-tanh ``u``."""
    return gaussian_log_prob(u, mean, log_std) - tanh_log_det_jacobian(u)


def sample_tanh_gaussian(
    key: jax.Array, mean: jax.Array, log_std: jax.Array
) -> Tuple[jax.Array, jax.Array]:
    """Reparameterised sample ``a = tanh(mean + std * eps)`` and its log-prob.

    Returns:
      ``action`` with the shape of ``mean``, ``log_prob`` with its last axis summed out.
    """
    u = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape, mean.dtype)
    return jnp.tanh(u), tanh_gaussian_log_prob(u, mean, log_std)
