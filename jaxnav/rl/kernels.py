"""Hand-written products and gradients behind ``HParams.precision="bfloat16"`` (``jaxnav.rl.networks``).

Why they exist: this CPU's bf16 units make some products faster and others slower
(docs/performance.md, "Precision"), and plain autodiff cannot choose per product, nor keep an LSTM's
backward loop from doing many products too small to keep the CPU busy. So:

* ``bf16_matmul`` (``nn.Dense``'s ``dot_general`` hook, ``bf16_dot_general``): bf16 inputs with
  float32 accumulation in the forward product and the input gradient; the weight gradient stays
  float32, where bf16 was slower in every layout tried.
* ``lstm_final_state``: the final hidden state of an LSTM over a window, with a hand-written VJP
  whose backward loop does one product per step and leaves the weight and input gradients to
  three large products over all steps. In float32 it is the VJP's math checked exactly against
  autodiff of flax's cell.
* ``bf16_dot`` and ``lstm_cell``: the product and the cell arithmetic these share with the
  networks' one-step acting (``networks.backbone_row``, ``networks.backbone_from_rows``).

Parameters, activations, gate arithmetic and weight gradients stay float32 throughout.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp


@jax.custom_vjp
def bf16_matmul(x: jax.Array, w: jax.Array) -> jax.Array:
    """``x (..., in) @ w (in, out)`` with bf16 inputs and float32 accumulation -> float32.

    The custom VJP picks each product's precision by what the CPU does fast (docs/performance.md, "Precision";
    2-core Sapphire Rapids, jax 0.10.2): the input gradient ``dy @ w.T`` is bf16 like the forward
    product, while the weight gradient ``x.T @ dy``, which contracts over the batch rows, is
    slower in bf16 than in float32 in every layout tried, so it stays float32 (as exact as
    float32 autodiff's)."""
    return bf16_dot(x, w.astype(jnp.bfloat16))


def bf16_dot(x: jax.Array, w_bf16: jax.Array) -> jax.Array:
    """``x (..., in) @ w_bf16 (in, out)``, ``x`` cast to ``w_bf16``'s dtype, accumulated in float32."""
    return jax.lax.dot_general(x.astype(w_bf16.dtype), w_bf16, (((x.ndim - 1,), (0,)), ((), ())),
                               preferred_element_type=jnp.float32)


def _bf16_matmul_fwd(x, w):
    w_bf16 = w.astype(jnp.bfloat16)
    return bf16_dot(x, w_bf16), (x, w_bf16)


def _bf16_matmul_bwd(res, dy):
    x, w_bf16 = res
    return _bf16_dot_t(dy, w_bf16), _weight_grad(x, dy)


def _bf16_dot_t(dy, w_bf16):
    """``dy (..., out) @ w.T`` in bf16 with float32 accumulation (contracting both last axes)."""
    return jax.lax.dot_general(dy.astype(w_bf16.dtype), w_bf16, (((dy.ndim - 1,), (1,)), ((), ())),
                               preferred_element_type=jnp.float32)


def _weight_grad(x, dy):
    """``sum over rows of x (..., in) outer dy (..., out)`` -> ``(in, out)``, in float32."""
    rows = tuple(range(x.ndim - 1))
    return jax.lax.dot_general(x, dy, ((rows, rows), ((), ())))


bf16_matmul.defvjp(_bf16_matmul_fwd, _bf16_matmul_bwd)


def bf16_dot_general(lhs: jax.Array, rhs: jax.Array, dimension_numbers, precision=None,
                     preferred_element_type=None) -> jax.Array:
    """``nn.Dense``'s ``dot_general`` hook: its one contraction, as ``bf16_matmul``."""
    if dimension_numbers != (((lhs.ndim - 1,), (0,)), ((), ())):
        raise NotImplementedError(f"bf16_matmul serves Dense's contraction only, got {dimension_numbers}")
    return bf16_matmul(lhs, rhs)


@partial(jax.custom_vjp, nondiff_argnums=(4,))
def lstm_final_state(seq: jax.Array, wi: jax.Array, wh: jax.Array, b: jax.Array, dtype=jnp.bfloat16) -> jax.Array:
    """Final hidden state ``(B, F)`` of an LSTM (gates i, f, g, o; zero initial carry) over
    ``seq (B, H, D)``, kernels ``wi (D, 4F)``, ``wh (F, 4F)``, bias ``b (4F,)``, multiplying in
    ``dtype`` (default bf16) with float32 accumulation (``float32``: the VJP's math checked exactly).

    A hand-written VJP, because autodiff of the step loop does three products per step in its
    backward loop, each too small to keep the CPU busy. Here the backward loop does one
    (``dz @ wh.T``, the only product the recurrence needs) and keeps every step's gate gradient
    ``dz``; the weight and input gradients are then three large products over all H steps at
    once."""
    return _lstm_forward(seq, wi, wh, b, dtype)[0]


def _lstm_forward(seq, wi, wh, b, dtype):
    wh_bf16, wi_low = wh.astype(dtype), wi.astype(dtype)
    F = wh.shape[0]
    zero = jnp.zeros((seq.shape[0], F), jnp.float32)
    if dtype == jnp.float32:
        # flax's cell's own operations in its order, step by step, so that the forward pass (and
        # acting) is nn.OptimizedLSTMCell's bit for bit
        xs = jnp.swapaxes(seq, 0, 1)
        pre = lambda h, x_t: (bf16_dot(h, wh_bf16) + b) + bf16_dot(x_t, wi_low)
    else:
        # the input projection of every step as one product before the loop
        xs = jnp.swapaxes(bf16_dot(seq, wi_low) + b, 0, 1)  # (H, B, 4F)
        pre = lambda h, zx_t: zx_t + bf16_dot(h, wh_bf16)

    def step(carry, x_t):
        c, h = carry
        c_new, h_new, gates = lstm_cell(pre(h, x_t), c)
        return (c_new, h_new), (gates, h, c_new)

    (_, h), saved = jax.lax.scan(step, (zero, zero), xs)
    return h, saved, wh_bf16


def lstm_cell(z: jax.Array, c: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Gate pre-activations ``z (B, 4F)`` (order i, f, g, o) and cell ``c (B, F)`` -> new cell,
    new hidden state and the gates ``(B, 4F)``, in ``nn.OptimizedLSTMCell``'s arithmetic."""
    F = c.shape[-1]
    i, f, o = (jax.nn.sigmoid(z[:, k * F:(k + 1) * F]) for k in (0, 1, 3))
    g = jnp.tanh(z[:, 2 * F:3 * F])
    c_new = f * c + i * g
    return c_new, o * jnp.tanh(c_new), jnp.concatenate([i, f, g, o], axis=-1)


def _lstm_fwd(seq, wi, wh, b, dtype):
    h, saved, wh_bf16 = _lstm_forward(seq, wi, wh, b, dtype)
    return h, (seq, wi, wh_bf16, saved)


def _lstm_bwd(dtype, res, dh):
    seq, wi, wh_bf16, (gates, h_prev, c_now) = res  # gates (H, B, 4F); the rest (H, B, F)
    c_prev = jnp.concatenate([jnp.zeros_like(c_now[:1]), c_now[:-1]])  # the carry each step started from
    F = dh.shape[-1]

    def step(carry, xs):
        dh, dc = carry
        act, c0, c1 = xs
        i, f, g, o = (act[:, k * F:(k + 1) * F] for k in range(4))
        tc = jnp.tanh(c1)
        dc = dc + dh * o * (1.0 - tc * tc)
        dz = jnp.concatenate([dc * g * i * (1.0 - i), dc * c0 * f * (1.0 - f), dc * i * (1.0 - g * g),
                              dh * tc * o * (1.0 - o)], axis=-1)
        return (_bf16_dot_t(dz, wh_bf16), dc * f), dz

    _, dz = jax.lax.scan(step, (dh, jnp.zeros_like(dh)), (gates, c_prev, c_now), reverse=True)
    dz_rows = jnp.swapaxes(dz, 0, 1)  # (B, H, 4F), as seq
    dseq = _bf16_dot_t(dz_rows, wi.astype(dtype))
    return dseq, _weight_grad(seq, dz_rows), _weight_grad(h_prev, dz), dz.sum((0, 1))


lstm_final_state.defvjp(_lstm_fwd, _lstm_bwd)
