"""Trajectories of several algorithms on the same maps (paper Fig. 5), and a GIF of one episode.

    python scripts/plot_trajectories.py --policies results/policies/v0 --env static2 \
        --out results/figures/trajectories_static2.png
    python scripts/plot_trajectories.py --policies results/policies/v0 --env dynamic --gif results/figures/episode.gif
    python scripts/plot_trajectories.py --policies results/policies/v2 results/policies/v2/tao_td3_h1 \
        --algos tao_td3 td3 td3_stacked --env dynamic-v2 --out results/figures/v2/trajectories_memory_dynamic.png

Maps come from evaluation keys (--seed), as in eval.py. Among the first --search episodes it shows
those where the algorithms' outcomes differ most (TAO-TD3 reaching the goal where a baseline
collides or times out: the wrap-around, narrow-passage and dead-end cases of the paper); with one
algorithm (as for the GIF), or no such case, the first algorithm's longest successful episodes.
Each policy is the first seed of its folder unless --policy-seed says otherwise. Several --policies
folders are read as eval.py reads them; a variant (`tao_td3 history=1`) is drawn dashed in its
algorithm's colour.
"""
import argparse
import os
import sys

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import jaxnav
from jaxnav.cli.evaluate import DEFAULT_POLICIES, check_request
from jaxnav.env import scenarios
from jaxnav.env.render import ALGO_COLORS as COLORS
from jaxnav.env.render import animate, draw_state
from jaxnav.rl import agents, policies, rollouts, tao


def record(env, params, hp, one, key):
    """Step one episode on the host (for pictures), with the same key use as rollouts.rollouts.
    -> list of states (the first one is the reset state), outcome string."""
    step = jax.jit(lambda k, s, a: env.step_env(k, s, a, params))
    act = jax.jit(lambda w: agents.act(one, w, jax.random.PRNGKey(0), False, hp))
    k_reset, key = jax.random.split(key)
    obs, state = jax.jit(lambda k: env.reset_env(k, params))(k_reset)
    window, states = tao.init_window(obs, hp.history), [state]
    while True:
        key, _, k_step = jax.random.split(key, 3)
        obs, state, _, done, info = step(k_step, state, act(window))
        window = tao.push_window(window, obs)
        states.append(state)
        if bool(done):
            outcome = "goal" if bool(info["goal"]) else "collision" if bool(info["collision"]) else "timeout"
            return states, outcome


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policies", nargs="+", default=[DEFAULT_POLICIES],
                   help="policy folders, as in eval.py (several: e.g. a variant's own folder)")
    p.add_argument("--algos", nargs="+", default=list(agents.PAPER_ALGORITHMS))
    p.add_argument("--env", default="static2")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--policy-seed", type=int, default=0)
    p.add_argument("--search", type=int, default=200, help="episodes searched for telling cases")
    p.add_argument("--panels", type=int, default=3)
    p.add_argument("--out", default=None, help="PNG of trajectories")
    p.add_argument("--gif", default=None, help="GIF of the first algorithm's first shown episode")
    args = p.parse_args()
    try:
        found = check_request([args.env], args.algos, args.policies)
    except (ValueError, FileNotFoundError) as err:
        sys.exit(f"error: {err}")
    if not found:
        sys.exit(f"error: no policies for {args.algos} in {', '.join(args.policies)}")
    loaded = {a: policies.load_policies(d) for a, d in found.items()}
    worlds_ = {policies.policy_world(meta) for _, _, meta in loaded.values()}
    if len(worlds_) > 1 and scenarios.split_name(args.env)[1] is None:
        sys.exit(f"error: the policies come from worlds {sorted(worlds_)}; "
                 f"name the scenario's version (--env {args.env}-v1)")
    args.env = policies.scenarios_for([args.env], next(iter(loaded.values()))[2])[0]
    env, params = jaxnav.make(args.env)
    keys = rollouts.episode_keys(args.seed, args.search)
    ones = {a: (hp, jax.tree.map(lambda x: x[args.policy_seed], ps)) for a, (hp, ps, _) in loaded.items()}
    outcomes = {a: rollouts.evaluate(env, params, hp, jax.tree.map(lambda x: x[None], one), keys)
                for a, (hp, one) in ones.items()}
    score = np.zeros(args.search)
    if "tao_td3" in outcomes:
        tao_goal = outcomes["tao_td3"]["goal"][0]
        for a, m in outcomes.items():
            if a != "tao_td3":
                score += tao_goal & ~m["goal"][0]
                # the selection is biased on purpose; say how often each side wins
                print(f"{args.env}, {args.search} episodes: tao_td3 reaches the goal where {a} does not in "
                      f"{int(np.sum(tao_goal & ~m['goal'][0]))}, "
                      f"the reverse in {int(np.sum(~tao_goal & m['goal'][0]))}")
    if not score.any():  # one algorithm (or no telling case): its longest successes show the most
        first = outcomes[next(iter(outcomes))]
        score = np.where(first["goal"][0], first["length"][0], -1).astype(float)
    chosen = np.argsort(-score, kind="stable")[: args.panels]
    if args.out:
        fig, axes = plt.subplots(1, len(chosen), figsize=(5 * len(chosen), 5.6), squeeze=False)
        for ax, i in zip(axes[0], chosen):
            labels = []
            for a, (hp, one) in ones.items():
                states, outcome = record(env, params, hp, one, keys[i])
                traj = np.array([np.asarray(s.pos) for s in states])
                if a == next(iter(ones)):
                    draw_state(ax, env, states[0], params, beams=False)
                # a variant: its algorithm's colour, dashed
                ax.plot(traj[:, 0], traj[:, 1], color=COLORS.get(policies.algorithm_of(a)), lw=1.8, label=a,
                        linestyle="-" if a == policies.algorithm_of(a) else "--")
                labels.append(f"{a}: {outcome}")
            # two outcomes a line: a panel's width
            lines = [", ".join(labels[j:j + 2]) for j in range(0, len(labels), 2)]
            ax.set_title("\n".join([f"{args.env}, episode {i}", *lines]), fontsize=9)
        handles, names = axes[0, 0].get_legend_handles_labels()
        fig.legend(handles, names, loc="lower center", ncol=len(names), frameon=False)
        fig.tight_layout(rect=(0, 0.05, 1, 1))
        os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
        fig.savefig(args.out, dpi=100, bbox_inches="tight")
        print(f"wrote {args.out}")
    if args.gif:
        a = next(iter(ones))
        hp, one = ones[a]
        states, outcome = record(env, params, hp, one, keys[chosen[0]])
        # ~120 frames: about 2 MB
        frames = animate(args.gif, env, states, params, trajectory_color=COLORS.get(policies.algorithm_of(a)),
                         title=lambda t: f"{a} on {args.env}: step {t}/{len(states) - 1} ({outcome})")
        print(f"wrote {args.gif} ({frames} frames of {len(states)} steps)")


if __name__ == "__main__":
    main()
