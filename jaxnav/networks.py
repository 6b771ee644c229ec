"""Actor-critic networks of Fig. 2 (flax.linen), LeakyReLU in every hidden layer.

Every network input is a window ``(B, H, obs_dim)``, oldest row first (``jaxnav.tao``).

* ``Backbone(recurrent=True)`` (TAO-TD3): the per-row feature MLP 128-64 runs on the
  ``(B*H, obs_dim)`` reshape (the paper's Implementation Detail), is reshaped back to
  ``(B, H, 64)`` and fed to a single-layer LSTM (hidden 64); the LSTM's final hidden state is
  the feature ``h`` ``(B, 64)``.
* ``Backbone(recurrent=False)`` (TD3, SAC baselines): the same 128-64 feature MLP on the
  **last row** of the window (the current observation), no LSTM. Any ``H >= 1`` works; the
  replay samples feed-forward batches with ``H = 1`` so nothing older is gathered.
* ``DeterministicActor``: MLP 400-300 on ``h``, then ``tanh`` -> ``(B, action_dim)``.
* ``GaussianActor`` (SAC): MLP 400-300 -> mean and log-std ``(B, action_dim)`` each, log-std
  clipped to ``[log 1e-3, 2]``; actions are ``tanh`` of a Gaussian sample, see
  ``sample_tanh_gaussian``.
* ``TwinQ``: two independent MLPs 400-300 on ``[h, u]`` -> ``(B,)`` each.

Backbone sharing (which params feed which head) is handled in ``jaxnav.agents.common``.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence, Tuple

import flax.linen as nn
import jax
import jax.numpy as jnp

LOG_STD_MIN = math.log(1e-3)
LOG_STD_MAX = 2.0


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

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for width in self.hidden:
            x = nn.leaky_relu(nn.Dense(width)(x), self.negative_slope)
        if self.out_dim is not None:
            x = nn.Dense(self.out_dim)(x)
        return x


class Backbone(nn.Module):
    """Feature extractor: window ``(B, H, obs_dim)`` -> feature ``h`` ``(B, F)``.

    ``F = lstm_size`` if ``recurrent`` else ``feature_sizes[-1]``.
    """

    recurrent: bool = True
    feature_sizes: Sequence[int] = (128, 64)
    lstm_size: int = 64
    negative_slope: float = 0.01

    @nn.compact
    def __call__(self, window: jax.Array) -> jax.Array:
        if window.ndim != 3:
            raise ValueError(f"window must be (B, H, obs_dim), got shape {window.shape}")
        mlp = MLP(self.feature_sizes, None, self.negative_slope, name="feature_mlp")
        if not self.recurrent:
            return mlp(window[:, -1, :])  # current observation only
        b, h, d = window.shape
        rows = mlp(window.reshape(b * h, d))  # per-row features on the (B*H, obs_dim) reshape
        seq = rows.reshape(b, h, rows.shape[-1])  # (B, H, feature)
        cell = nn.OptimizedLSTMCell(self.lstm_size, recurrent_kernel_init=orthogonal_init, name="lstm")
        outputs = nn.RNN(cell)(seq)  # (B, H, lstm_size), zero initial carry
        return outputs[:, -1, :]  # final hidden state


class DeterministicActor(nn.Module):
    """``h (B, F) -> tanh(MLP(h)) (B, action_dim)`` in ``[-1, 1]``."""

    hidden: Sequence[int] = (400, 300)
    action_dim: int = 2
    negative_slope: float = 0.01

    @nn.compact
    def __call__(self, h: jax.Array) -> jax.Array:
        return jnp.tanh(MLP(self.hidden, self.action_dim, self.negative_slope)(h))


class GaussianActor(nn.Module):
    """``h (B, F) -> (mean (B, A), log_std (B, A))``, log_std clipped to the given range."""

    hidden: Sequence[int] = (400, 300)
    action_dim: int = 2
    negative_slope: float = 0.01
    log_std_min: float = LOG_STD_MIN
    log_std_max: float = LOG_STD_MAX

    @nn.compact
    def __call__(self, h: jax.Array) -> Tuple[jax.Array, jax.Array]:
        out = MLP(self.hidden, 2 * self.action_dim, self.negative_slope)(h)
        mean, log_std = jnp.split(out, 2, axis=-1)
        return mean, jnp.clip(log_std, self.log_std_min, self.log_std_max)


class TwinQ(nn.Module):
    """``(h (B, F), u (B, A)) -> (q1 (B,), q2 (B,))`` from two independent MLPs."""

    hidden: Sequence[int] = (400, 300)
    negative_slope: float = 0.01

    @nn.compact
    def __call__(self, h: jax.Array, u: jax.Array) -> Tuple[jax.Array, jax.Array]:
        x = jnp.concatenate([h, u], axis=-1)
        q1 = MLP(self.hidden, 1, self.negative_slope, name="q1")(x)[..., 0]
        q2 = MLP(self.hidden, 1, self.negative_slope, name="q2")(x)[..., 0]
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
