"""Where training's time goes: the parts of one episode's updates and of one rollout step, timed alone.

    python bench/train_profile.py                   # TAO-TD3, 5 seeds on one device
    python bench/train_profile.py --algo td3
    python bench/train_profile.py --rollout-only    # the acting parts alone

Training runs each device's seeds under `vmap` (`train.py` shards 10 seeds over the 2 cores, so a
device holds 5); this times one device's share the same way, in milliseconds per call for all
`--seeds`. Each part runs `--calls` times inside one jitted `lax.scan` whose inputs change every
iteration (the windows are nudged by a key-dependent amount), so that XLA can neither hoist it out
of the loop nor delete it, and its outputs are summed. Medians of `--repeats` runs after compilation.

Update parts: the whole update of an episode (`agents.update`: 10 critic and 5 actor steps), one
critic step (target and regression), the TD3 target alone, one actor step, the critic's backbone
forward and forward+backward on a batch of windows. Rollout parts, per environment step: the
actor's action as training takes it (`agents.window_policy`: a new observation's row, then the
action on the window of rows), the same action from `agents.act` on the window of observations
(how training acted before commit e21ea36, 2026-12-14), the environment's step, and actor and environment together.
"""
from __future__ import annotations

import argparse
import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=1")

import jax

import jaxnav
from jaxnav.rl import agents, networks, replay, tao, training
from jaxnav.rl.agents import common, sac, td3
from jaxnav.timing import median_time, per_call_time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", default="tao_td3", choices=agents.ALGORITHMS)
    parser.add_argument("--seeds", type=int, default=5, help="seeds on the device (train.py: 10 over 2 cores)")
    parser.add_argument("--precision", default="float32", choices=networks.PRECISIONS)
    parser.add_argument("--calls", type=int, default=10, help="calls per timed scan")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--rollout-only", action="store_true", help="time the rollout parts only")
    args = parser.parse_args()

    env, params = jaxnav.make("training")
    hp = agents.HParams(algorithm=args.algo, precision=args.precision)
    tr = training.make_train(hp, env, params)
    ts = jax.jit(jax.vmap(tr.init))(jax.random.split(jax.random.PRNGKey(0), args.seeds))
    ts, _ = jax.jit(jax.vmap(tr.train_chunk, in_axes=(0, None)), static_argnums=1)(ts, 3)  # replay holds a batch
    hist = hp.replay_history
    sample = lambda rs, k: replay.sample(rs, k, hp.batch_size, hist, replay.num_valid(rs, hist))
    batch = jax.jit(jax.vmap(sample))(ts.replay, jax.random.split(jax.random.PRNGKey(1), args.seeds))
    algo = sac if hp.is_sac else td3

    def nudged(b, k):  # new windows every call, so that nothing is loop-invariant
        return {**b, "obs": b["obs"] + 1e-3 * jax.random.uniform(k),
                "next_obs": b["next_obs"] + 1e-3 * jax.random.uniform(k)}

    features = lambda p, obs: common.critic_features(p["critic"], obs, hp)
    parts = {
        "update (whole episode)": (lambda a, rs, k: agents.update(a, rs, k, hp)[1], ts.replay),
        "critic step": (lambda a, b, k: algo.critic_step(a, nudged(b, k), k, hp), batch),
        "actor step": (lambda a, b, k: algo.actor_step(a, nudged(b, k), k, hp), batch),
        "backbone forward": (lambda a, b, k: features(a.params, nudged(b, k)["obs"]), batch),
        "backbone forward+backward": (lambda a, b, k: jax.grad(
            lambda p: features(p, nudged(b, k)["obs"]).sum())(a.params), batch),
    }
    if not hp.is_sac:
        parts["TD3 target alone"] = (lambda a, b, k: td3.td3_target(a.target_params, nudged(b, k), k, hp), batch)

    def per_call(fn, second):
        vmapped = lambda agent, second, k: jax.vmap(fn, in_axes=(0, 0, None))(agent, second, k)
        return per_call_time(vmapped, ts.agent, second, calls=args.calls, repeats=args.repeats)

    print(f"# {args.algo} ({args.precision}), {args.seeds} seeds under vmap on one of {len(jax.devices())} device(s), "
          f"{os.cpu_count()} cpus; ms per call for all seeds (medians of {args.repeats} x {args.calls})")
    for name, (fn, second) in ({} if args.rollout_only else parts).items():
        print(f"{name:>28}: {per_call(fn, second) * 1e3:8.2f}", flush=True)

    # Rollout, per environment step: a scan of 300 steps that never stops early.
    T = 300

    def steps(actor: str | None, with_env: bool):
        """actor: "rows" (`agents.window_policy`, as training acts), "window" (`agents.act` on the
        window of observations) or None (random actions)."""
        pi = lambda p: agents.window_policy(p, True, hp) if actor == "rows" else tao.as_window_policy(
            lambda window, k: agents.act(p, window, k, True, hp))

        def f(p, key):
            k_reset, k_loop = jax.random.split(key)
            obs0, st = env.reset_env(k_reset, params)
            policy = pi(p)

            def body(carry, k):
                st, window, last = carry
                k_act, k_step = jax.random.split(k)
                if actor:
                    action = policy.act(window, k_act)
                else:
                    action = jax.random.uniform(k_act, (2,), minval=-1.0, maxval=1.0)
                if with_env:
                    obs, st, reward, done, _ = env.step_env(k_step, st, action, params)
                else:  # a new observation from the action alone
                    obs, reward, done = last * 0.5 + 0.1 * action.sum(), 0.0, False
                return (st, tao.push_window(window, policy.row(obs)), obs), obs.sum() + reward + done + action.sum()

            carry = (st, tao.init_window(policy.row(obs0), hist), obs0)
            return jax.lax.scan(body, carry, jax.random.split(k_loop, T))[1].sum()

        keys = jax.random.split(jax.random.PRNGKey(4), args.seeds)
        return median_time(jax.jit(jax.vmap(f)), ts.agent.params, keys, repeats=args.repeats) / T

    for name, a, e in [("rollout step: actor alone", "rows", False),
                       ("actor on observation windows", "window", False),
                       ("rollout step: env alone", None, True),
                       ("rollout step: actor + env", "rows", True)]:
        print(f"{name:>28}: {steps(a, e) * 1e3:8.3f}", flush=True)

if __name__ == "__main__":
    main()
