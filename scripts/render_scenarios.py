"""Draw one sample map of each Table I scenario of each world version:

    python scripts/render_scenarios.py [--out DIR] [--seed N] [--versions v0 v1]

writes DIR/<scenario>-<version>.png and DIR/all-<version>.png (the same keys in every version).
"""
import argparse
import os

import jax
import matplotlib

matplotlib.use("Agg")  # a file, never a window
import matplotlib.pyplot as plt  # noqa: E402

import jaxnav  # noqa: E402
from jaxnav.env import render  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="results/scenarios")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--versions", nargs="+", default=list(jaxnav.VERSIONS))
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    count = 0
    for version in args.versions:
        names = jaxnav.scenario_names(version)
        fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 4.3))
        for i, name in enumerate(names):
            env, params = jaxnav.make(name)
            _, state = jax.jit(env.reset)(jax.random.PRNGKey(args.seed + i), params)
            z_s, z_d, rho = jaxnav.SCENARIOS[name.rsplit("-", 1)[0]]
            title = f"{name}: {z_s}/{z_d} obstacles, ρ={rho}"
            render.save_state(os.path.join(args.out, f"{name}.png"), env, state, params, title=title)
            render.draw_state(axes[i], env, state, params, title=title)
        fig.tight_layout()
        fig.savefig(os.path.join(args.out, f"all-{version}.png"), dpi=90)
        plt.close(fig)
        count += len(names) + 1
    print(f"wrote {count} images to {args.out}")


if __name__ == "__main__":
    main()
