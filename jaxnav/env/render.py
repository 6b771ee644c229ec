"""Matplotlib drawings of a navigation state: obstacles, UAV and heading, goal, beams, trajectory;
`animate` writes a GIF of an episode."""
from __future__ import annotations

import os
from typing import Callable, Sequence

# The caller's matplotlib backend is left as it is (an inline notebook plot stays inline); the
# command-line scripts choose Agg themselves, before they import this module.
import jax
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.patches import Circle, Polygon

from jaxnav.env import geometry
from jaxnav.env.navenv import EnvParams, EnvState, NavEnv

# One colour per algorithm, so a reader can match lines and bars across every figure; none is
# orange, the colour of moving obstacles in `draw_state`.
ALGO_COLORS = {"tao_td3": "tab:red", "td3": "tab:green", "sac": "tab:blue", "td3_stacked": "tab:purple"}


def draw_state(
    ax,
    env: NavEnv,
    state: EnvState,
    params: EnvParams,
    beams: bool = True,
    trajectory: np.ndarray | None = None,
    trajectory_color: str = "tab:red",
    title: str | None = None,
) -> plt.Axes:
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


def animate(
    path: str,
    env: NavEnv,
    states: Sequence[EnvState] | EnvState,
    params: EnvParams,
    title: str | Callable[[int], str] | None = None,
    trajectory: bool = True,
    trajectory_color: str = "tab:red",
    beams: bool = True,
    fps: float = 10.0,
    max_frames: int = 120,
    dpi: int = 80,
) -> int:
    """Write a GIF of an episode to `path` -> the number of frames.

    `states` is a list of (unbatched) states or one state pytree stacked along a leading time
    axis (what `jax.lax.scan` of `env.step_env` returns). Frame t draws state t with
    `draw_state` (beams, and the path flown so far when `trajectory`); `title` is a string or a
    function of t. At most `max_frames` frames: a longer episode shows every k-th state (and the
    last), played at `fps / k` frames per second so that it keeps its pace (`fps` states per
    second)."""
    if isinstance(states, (list, tuple)):
        seq = list(states)
    elif np.ndim(states.pos) == 2:
        seq = [jax.tree.map(lambda x, t=t: x[t], states) for t in range(np.shape(states.pos)[0])]
    else:
        seq = []
    if not seq or any(np.ndim(s.pos) != 1 for s in seq):
        raise ValueError("states must be a non-empty list of unbatched states or states stacked along time")
    if max_frames < 2:
        raise ValueError(f"max_frames must be >= 2 (the first and last states), got {max_frames}")
    n = len(seq)
    stride = max(1, -(-(n - 1) // (max_frames - 1)))
    frames = list(range(0, n, stride))
    if frames[-1] != n - 1:
        frames.append(n - 1)  # still at most max_frames
    traj = np.array([np.asarray(s.pos) for s in seq])
    fig, ax = plt.subplots(figsize=(5, 5))

    def frame(t):
        ax.clear()
        draw_state(ax, env, seq[t], params, beams=beams, trajectory=traj[: t + 1] if trajectory else None,
                   trajectory_color=trajectory_color, title=title(t) if callable(title) else title)

    anim = FuncAnimation(fig, frame, frames=frames)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    anim.save(path, writer=PillowWriter(fps=fps / stride), dpi=dpi)
    plt.close(fig)
    return len(frames)
