"""Draw one sample map of each Table I scenario: python scripts/render_scenarios.py [--out DIR] [--seed N]"""
import argparse
import os

import jax
import matplotlib.pyplot as plt

import jaxnav
import jaxnav.render
from jaxnav.render import draw_state


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="results/scenarios")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    names = list(jaxnav.SCENARIOS)
    fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 4.3))
    for i, name in enumerate(names):
        env, params = jaxnav.make(name)
        _, state = jax.jit(env.reset)(jax.random.PRNGKey(args.seed + i), params)
        z_s, z_d, rho = jaxnav.SCENARIOS[name]
        title = f"{name}: {z_s}/{z_d} obstacles, ρ={rho}"
        jaxnav.render.save_state(os.path.join(args.out, f"{name}.png"), env, state, params, title=title)
        draw_state(axes[i], env, state, params, title=title)
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "all.png"), dpi=90)
    print(f"wrote {len(names) + 1} images to {args.out}")


if __name__ == "__main__":
    main()
