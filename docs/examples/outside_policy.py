"""Write an agent of your own as a peer policy folder, so that eval.py flies it on the committed
Monte Carlo episodes beside jaxnav's agents, with jaxnav alone.

    python docs/examples/outside_policy.py --out my_ppo --episodes 100
    python eval.py --policies my_ppo --algos ppo --env all-v2 --episodes 3000 --no-reference

The actor here is a Flax MLP of your own naming and layout, as a PureJaxRL or hand-written PPO
keeps it, initialised for two seeds (untrained: the point is the file, not the policy). Its
parameters are renamed into the `gaussian_mlp` layout of `jaxnav.rl.peers` and saved with their
observation normalisation; the folder is then loaded back, checked to act as the network it came
from, and flown. The algorithm name must be one of `jaxnav.rl.peers.ALGORITHMS` (a Gaussian MLP
policy is a `ppo`); `library` in policy.json says who trained it.
"""
import argparse

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

import jaxnav
from jaxnav.env import scenarios
from jaxnav.rl import peers, policies, rollouts, statistics

HIDDEN = (64, 64)


class MyActor(nn.Module):
    """Your network: obs (B, obs_dim) -> the Gaussian's mean (B, 2); its log std is a parameter."""

    @nn.compact
    def __call__(self, obs):
        x = obs
        for i, width in enumerate(HIDDEN):
            x = jnp.tanh(nn.Dense(width, name=f"hidden_{i}")(x))
        self.param("log_std", nn.initializers.zeros, (2,))
        return nn.Dense(2, name="mean")(x)


def to_peer_layout(params: dict) -> dict:
    """MyActor's parameters -> `peers`' `gaussian_mlp` layout (rejax's names), leading axes kept."""
    p = params["params"]
    return {"params": {"features": {f"Dense_{i}": p[f"hidden_{i}"] for i in range(len(HIDDEN))},
                       "action_mean": p["mean"], "action_log_std": p["log_std"]}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="my_ppo", help="the peer policy folder to write")
    ap.add_argument("--env", default="training-v2", help="the scenario to fly it on")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seeds", type=int, default=2)
    args = ap.parse_args(argv)

    name = scenarios.full_name(args.env)  # versioned: a bare "training" is today's world's
    env, env_params = jaxnav.make(name)
    obs_dim = env.observation_space(env_params).shape[0]
    actor = MyActor()
    keys = jax.random.split(jax.random.PRNGKey(0), args.seeds)
    params = jax.vmap(lambda k: actor.init(k, jnp.zeros((1, obs_dim))))(keys)  # leading seed axis S
    # The running statistics your trainer normalised observations with, one set per seed (S, obs_dim);
    # made up here, but not the identity, so that the check below covers the normalisation too.
    rng = np.random.default_rng(0)
    obs_mean = rng.uniform(0.0, 1.0, (args.seeds, obs_dim)).astype(np.float32)
    obs_var = rng.uniform(0.5, 2.0, (args.seeds, obs_dim)).astype(np.float32)

    spec = peers.PeerSpec(algorithm="ppo", network="gaussian_mlp", hidden=HIDDEN, activation="tanh", history=1,
                          normalize=True)
    trained = {"env": name, "world": scenarios.split_name(name)[1], "seeds": args.seeds,
               "library": "my own PPO, untrained"}
    peers.save_policies(args.out, spec, {"actor": to_peer_layout(params), "obs_mean": obs_mean, "obs_var": obs_var},
                        trained)

    # Loaded back as eval.py loads it: it acts as the network it came from (the mean, clipped to [-1, 1]).
    hp, stacked, meta = policies.load_policies(args.out)
    obs = jax.random.uniform(jax.random.PRNGKey(1), (32, obs_dim))
    normed = (obs - obs_mean[:, None]) / jnp.sqrt(obs_var[:, None] + peers.NORM_EPS)  # (S, 32, obs_dim)
    mine = jnp.clip(jax.vmap(actor.apply)(params, normed), -1.0, 1.0)  # (S, 32, 2)
    theirs = jax.vmap(lambda p: jax.vmap(lambda o: peers.deterministic_action(hp, p, o))(obs))(stacked)
    print(f"wrote {args.out}; largest action difference from MyActor: {float(jnp.max(jnp.abs(mine - theirs))):.1e}")

    keys = rollouts.episode_keys(0, args.episodes)  # eval.py --seed 0: its maps, starts and goals
    per_seed = statistics.seed_metrics(rollouts.evaluate(env, env_params, hp, stacked, keys), float(env_params.dt))
    s = statistics.across_seeds(per_seed["goal_rate"])
    print(f"{policies.policy_name(meta)} on {name}, {args.episodes} episodes: goal_rate {s['mean']:.3f} "
          f"({s['n']} seeds)")
    print(f"python eval.py --policies {args.out} --algos ppo --env all-v2 --episodes 3000 --no-reference")


if __name__ == "__main__":
    main()
