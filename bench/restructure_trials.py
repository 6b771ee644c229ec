"""Two restructurings of the updates that issue 12 proposed, timed against what training does now.

    python bench/restructure_trials.py

* Twin Q heads as one product: the two 400-300 critics' forward and backward as two MLPs (today)
  against one MLP over stacked weights, so that each layer is a single batched product.
* Online and target backbone in one loop: the critic's LSTM backbone on the current windows
  (online weights) and on the next windows (target weights) as two passes (today) against one
  pass over stacked weights.

Both run as training runs them: 5 seeds under `vmap` on one device (`train.py`'s share per
device), batch 64, H = 20, inside a jitted `lax.scan` of `--calls` calls whose inputs change every
call. Milliseconds per call for all seeds, medians of `--repeats`, each pair timed alternately
`--rounds` times so that a drift of the machine shows.
"""
from __future__ import annotations

import argparse
import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=1")

import jax
import jax.numpy as jnp

from jaxnav.rl import agents
from jaxnav.rl.agents import common
from jaxnav.timing import per_call_time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--calls", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    S, B = args.seeds, 64

    def timed(fn, *inputs):  # fn(*inputs, eps) under vmap over seeds; ms per call
        vmapped = lambda *a: jax.vmap(fn, in_axes=(0,) * len(inputs) + (None,))(
            *a[:-1], 1e-3 * jax.random.uniform(a[-1]))
        return per_call_time(vmapped, *inputs, calls=args.calls, repeats=args.repeats) * 1e3

    # --- twin Q heads: gradients of the twin regression loss with respect to both heads
    hp = agents.HParams(algorithm="td3")
    state = jax.jit(jax.vmap(lambda k: agents.init(k, hp)))(jax.random.split(jax.random.PRNGKey(0), S))
    q_params = state.params["critic"]["q"]["params"]
    heads = [q_params["q1"], q_params["q2"]]
    h = jax.random.normal(jax.random.PRNGKey(1), (S, B, common.feature_dim(hp)))
    u = jax.random.uniform(jax.random.PRNGKey(2), (S, B, hp.action_dim), minval=-1.0, maxval=1.0)

    def mlp(tree, x):
        layers = [tree[name] for name in sorted(tree, key=lambda n: int(n.split("_")[-1]))]
        for i, layer in enumerate(layers):
            x = x @ layer["kernel"] + layer["bias"]
            if i < len(layers) - 1:
                x = jax.nn.leaky_relu(x, hp.negative_slope)
        return x[..., 0]

    def twin_loss(pair, h, u, stacked):
        if stacked:
            x = jnp.concatenate([h, u], -1)
            q1, q2 = jax.vmap(mlp, in_axes=(0, None))(jax.tree.map(lambda a, b: jnp.stack([a, b]), *pair), x)
        else:  # what training runs: flax's TwinQ
            q1, q2 = common.q_values({"q": {"params": {"q1": pair[0], "q2": pair[1]}}}, h, u, hp)
        return jnp.mean(q1**2) + jnp.mean(q2**2)

    def twin(stacked):
        return lambda pair, h, u, eps: jax.grad(twin_loss)(pair, h + eps, u, stacked)

    # --- online and target backbone passes
    tao = agents.HParams(algorithm="tao_td3")
    tstate = jax.jit(jax.vmap(lambda k: agents.init(k, tao)))(jax.random.split(jax.random.PRNGKey(0), S))
    online = tstate.params["critic"]
    target = jax.tree.map(lambda x: 0.99 * x, tstate.target_params["critic"])
    obs = jax.random.uniform(jax.random.PRNGKey(3), (S, B, tao.history, tao.obs_dim))
    nxt = obs + 0.01
    features = lambda p, o: common.critic_features(p, o, tao)

    def passes(merged):
        def f(on, tg, o, n, eps):
            if merged:
                both = jax.tree.map(lambda a, b: jnp.stack([a, b]), on, tg)
                return jax.vmap(features)(both, jnp.stack([o + eps, n + eps]))
            return features(on, o + eps), features(tg, n + eps)
        return f

    trials = [
        ("twin Q heads, forward + backward", "two MLPs (today)", "one stacked MLP",
         lambda: timed(twin(False), heads, h, u), lambda: timed(twin(True), heads, h, u)),
        ("LSTM backbone, online + target forward", "two passes (today)", "one stacked pass",
         lambda: timed(passes(False), online, target, obs, nxt), lambda: timed(passes(True), online, target, obs, nxt)),
    ]
    print(f"# {S} seeds under vmap on one device, batch {B}; ms per call for all seeds "
          f"(medians of {args.repeats} x {args.calls}), {args.rounds} alternating rounds")
    for what, today_name, new_name, today, new in trials:
        a, b = [], []
        for _ in range(args.rounds):
            a.append(today())
            b.append(new())
        print(f"{what}: {today_name} " + " / ".join(f"{x:.2f}" for x in a) + f"; {new_name} "
              + " / ".join(f"{x:.2f}" for x in b)
              + f"  (new / today, medians: {sorted(b)[len(b) // 2] / sorted(a)[len(a) // 2]:.2f}x)",
              flush=True)


if __name__ == "__main__":
    main()
