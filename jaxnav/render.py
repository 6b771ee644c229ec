"""Matplotlib drawings of a navigation state: obstacles, UAV and heading, goal, beams, trajectory."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from jaxnav import geometry  # noqa: E402
from jaxnav.env import EnvParams, EnvState, NavEnv  # noqa: E402

# One colour per algorithm, so a reader can match lines and bars across every figure.
ALGO_COLORS = {"tao_td3": "tab:red", "td3": "tab:green", "sac": "tab:blue"}


def draw_state(
    ax,
    env: NavEnv,
    state: EnvState,
    params: EnvParams,
    beams: bool = True,
    trajectory: np.ndarray | None = None,
    trajectory_color: str = "tab:red",
    title: str | None = None,
):
    """Draw one (unbatched) state on `ax`. `trajectory` is an optional (T, 2) array of positions."""
    L = float(params.map_size)
    ax.set_xlim(0, L)
    ax.set_ylim(0, L)
    ax.set_aspect("equal")
    ax.add_patch(Polygon([[0, 0], [L, 0], [L, L], [0, L]], closed=True, fill=False, lw=2, ec="k"))
    centres = np.asarray(state.centres)
    shapes = np.asarray(state.shapes)
    for j in range(centres.shape[0]):
        if not bool(state.active[j]):
            continue
        n = int(state.num_vertices[j])
        color = "tab:orange" if bool(state.dynamic[j]) else "0.35"
        ax.add_patch(Polygon(centres[j] + shapes[j, :n], closed=True, fc=color, ec="k", lw=0.8, alpha=0.85))
        if bool(state.dynamic[j]):
            v = np.asarray(state.velocity[j])
            ax.arrow(*centres[j], *(3.0 * v), width=0.03, color="darkred", length_includes_head=True)
    pos = np.asarray(state.pos)
    if beams:
        segs, mask = env.obstacle_segments(state, params)
        angles = env.beam_angles(state, params)
        dist = np.asarray(geometry.cast_rays(state.pos, angles, segs, mask, params.max_range))
        angles = np.asarray(angles)
        ends = pos + dist[:, None] * np.stack([np.cos(angles), np.sin(angles)], -1)
        hit = dist < float(params.max_range)
        for e in ends[::3]:
            ax.plot([pos[0], e[0]], [pos[1], e[1]], color="gold", lw=0.5, alpha=0.7, zorder=1)
        ax.scatter(ends[hit, 0], ends[hit, 1], s=3, color="tab:red", zorder=3)
    if trajectory is not None:
        ax.plot(trajectory[:, 0], trajectory[:, 1], color=trajectory_color, lw=1.5, zorder=4)
    ax.add_patch(Circle(pos, float(params.uav_radius), color="tab:blue", zorder=5))
    yaw = float(state.yaw)
    ax.arrow(pos[0], pos[1], 0.6 * np.cos(yaw), 0.6 * np.sin(yaw), width=0.04, color="tab:blue", zorder=5)
    goal = np.asarray(state.goal)
    ax.add_patch(Circle(goal, float(params.goal_radius), fc="none", ec="tab:green", lw=2, zorder=5))
    ax.plot(*goal, marker="*", color="tab:green", ms=12, zorder=5)
    if title:
        ax.set_title(title)
    ax.set_xticks([])
    ax.set_yticks([])
    return ax


def save_state(path: str, env: NavEnv, state: EnvState, params: EnvParams, **kwargs) -> None:
    fig, ax = plt.subplots(figsize=(5, 5))
    draw_state(ax, env, state, params, **kwargs)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
