"""The host side of training: chunks of jitted episodes, evaluation, logs, checkpoints, export.

`run(config, out_dir, resume)` is what `train.py` calls. The run folder holds
`config.json`, `metrics.csv` (one row per seed per evaluation), `train_log.csv` (per chunk,
per seed), `checkpoint/` (orbax, the full vmapped TrainState) and, at the end, `policy/`
(actor parameters only, what `eval.py` loads).
"""
from __future__ import annotations

import csv
import dataclasses
import json
import os
import shutil
import time

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

import jaxnav
from jaxnav import agents, evaluation, scenarios, training


@dataclasses.dataclass
class RunConfig:
    """Everything that defines a run; `hp` holds the agent's hyperparameters."""

    algorithm: str = "tao_td3"
    seeds: int = 10
    episodes: int = 10_000  # per seed (paper)
    env: str = "training"  # a bare name means the latest world version; stored versioned
    eval_every: int = 100  # episodes between evaluations (paper)
    eval_episodes: int = 30  # random `training` maps per evaluation (paper)
    seed: int = 0  # base seed; seed i uses fold_in(PRNGKey(seed), i)
    hp: dict = dataclasses.field(default_factory=dict)  # HParams overrides

    def __post_init__(self):
        self.env = scenarios.full_name(self.env)  # raises on an unknown scenario

    @property
    def world(self) -> str:
        return scenarios.split_name(self.env)[1]

    @classmethod
    def from_json(cls, saved: dict) -> "RunConfig":
        """A saved config.json; runs from before world versions named a bare scenario of v0."""
        saved = dict(saved, env=scenarios.full_name(saved.get("env", "training"), "v0"))
        return cls(**saved)

    def validate(self) -> None:
        if self.algorithm not in agents.ALGORITHMS:
            raise ValueError(f"algorithm={self.algorithm!r} is unknown; allowed: {', '.join(agents.ALGORITHMS)}")
        for name in ("seeds", "episodes", "eval_every", "eval_episodes"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        self.hparams()  # raises on bad hyperparameters

    def hparams(self) -> agents.HParams:
        return agents.HParams(algorithm=self.algorithm, **self.hp)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def seed_keys(config: RunConfig) -> jax.Array:
    base = jax.random.PRNGKey(config.seed)
    return jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.arange(config.seeds))


class Run:
    """Compiled functions for one config, shared by training, resuming and tests."""

    def __init__(self, config: RunConfig, devices=None):
        config.validate()
        self.config = config
        self.sharding = training.seed_sharding(config.seeds, devices)
        self.hp = config.hparams()
        env, params = jaxnav.make(config.env)
        # In-training evaluation on `training` of the run's own world version.
        _, eval_params = jaxnav.make(f"training-{config.world}", env=env)
        self.trainer = training.make_train(self.hp, env, params, eval_params, config.eval_episodes)
        self.init = jax.jit(jax.vmap(self.trainer.init))
        self.chunk = jax.jit(jax.vmap(self.trainer.train_chunk, in_axes=(0, None)), static_argnums=1)
        self.evaluate = jax.jit(jax.vmap(self.trainer.evaluate))

    def shard(self, tree):
        """Place every leaf's seed axis on the devices (jit keeps the placement)."""
        return jax.device_put(tree, self.sharding)

    def initial_state(self) -> training.TrainState:
        return self.init(self.shard(seed_keys(self.config)))

    def eval_keys(self, episode: int) -> jax.Array:
        # Same maps for every seed at a given evaluation, independent of the training keys.
        key = jax.random.fold_in(jax.random.PRNGKey(10_000 + self.config.seed), episode)
        return self.shard(jnp.broadcast_to(key, (self.config.seeds, *key.shape)))


def save_checkpoint(out_dir: str, ts: training.TrainState) -> None:
    """Write the new checkpoint beside the old one and swap by renames, so that a stop at any
    moment leaves one complete checkpoint (`checkpoint/` or, mid-swap, `checkpoint.old/`)."""
    path = os.path.abspath(os.path.join(out_dir, "checkpoint"))
    tmp, old = path + ".tmp", path + ".old"
    if os.path.exists(tmp):
        shutil.rmtree(tmp)
    ckpt = ocp.StandardCheckpointer()
    ckpt.save(tmp, ts)
    ckpt.wait_until_finished()
    if os.path.exists(path):
        if os.path.exists(old):
            shutil.rmtree(old)
        os.rename(path, old)
    os.rename(tmp, path)
    if os.path.exists(old):
        shutil.rmtree(old)


def load_checkpoint(out_dir: str, like: training.TrainState) -> training.TrainState:
    path = os.path.abspath(os.path.join(out_dir, "checkpoint"))
    if not os.path.isdir(path) and os.path.isdir(path + ".old"):
        path = path + ".old"  # stopped between the two renames of save_checkpoint
    if not os.path.isdir(path):
        raise FileNotFoundError(f"--resume: no checkpoint in {out_dir}")
    return ocp.StandardCheckpointer().restore(path, like)


def _drop_rows_after(path: str, episode: int) -> None:
    """Forget CSV rows logged after the checkpoint (a stop between logging and saving), and a last
    row cut short by a stop in the middle of writing it; no rows at all before any checkpoint."""
    if not os.path.exists(path):
        return
    with open(path, newline="") as f:
        text = f.read()
    rows = list(csv.DictReader(text.splitlines()))
    complete = lambda r: None not in r and all(v not in (None, "") for v in r.values())
    kept = [r for r in rows if complete(r) and int(r["episode"]) <= episode]
    if not kept:
        os.remove(path)
    elif len(kept) != len(rows) or not text.endswith("\n"):
        with open(path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(kept)


def export_policy(path: str, config: RunConfig, ts: training.TrainState) -> str:
    """What acting needs, for every seed (`evaluation.policy_params`), into the folder `path`."""
    stacked = evaluation.policy_params(jax.device_get(ts.agent.params), config.hparams())
    evaluation.save_policies(path, stacked, config.hp, config.algorithm,
                             {"episodes": int(ts.episode[0]), "seeds": config.seeds, "env": config.env,
                              "world": config.world})
    return path


def _append_csv(path: str, rows: list[dict]) -> None:
    new = not os.path.exists(path)
    with open(path, "a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        if new:
            writer.writeheader()
        writer.writerows(rows)


def _check_finite(log: dict, first_episode: int) -> None:
    """Raise with the first episode and seed whose loss is not finite."""
    for name in ("critic_loss", "actor_loss"):
        values = np.asarray(log[name])  # (seeds, episodes)
        bad = ~np.isfinite(values)
        if bad.any():
            seed, ep = np.argwhere(bad)[0]
            raise FloatingPointError(f"{name} is not finite at episode {first_episode + ep + 1}, seed {seed}")


def run(config: RunConfig, out_dir: str, resume: bool = False, log=print, runner: Run | None = None) -> training.TrainState:
    """Train (or resume) into `out_dir`; evaluate every `eval_every` episodes; export at the end.

    `resume=True` continues from the checkpoint, or starts at episode 0 when there is none yet (a
    run stopped before its first checkpoint); either way it refuses a folder trained with other
    settings."""
    requested_resume = resume
    cfg_path = os.path.join(out_dir, "config.json")
    has_ckpt = any(os.path.isdir(os.path.join(out_dir, c)) for c in ("checkpoint", "checkpoint.old"))
    if resume and os.path.exists(cfg_path):
        with open(cfg_path) as f:
            saved = RunConfig.from_json(json.load(f)).to_json()
        saved_cmp = {k: v for k, v in saved.items() if k != "episodes"}
        mine = {k: v for k, v in json.loads(json.dumps(config.to_json())).items() if k != "episodes"}
        if saved_cmp != mine:
            diff = sorted(k for k in set(saved_cmp) | set(mine) if saved_cmp.get(k) != mine.get(k))
            raise ValueError(f"--resume: {out_dir} was trained with other settings (differ: {', '.join(diff)})")
    elif resume and has_ckpt:
        raise FileNotFoundError(f"--resume: {out_dir} has a checkpoint but no config.json (not a run folder)")
    elif not resume and has_ckpt:
        raise FileExistsError(f"{out_dir} already holds a run; use --resume or another --out")
    runner = Run(config) if runner is None else runner
    ts = runner.initial_state()
    # A requeued job repeats its command: `--resume` before the first checkpoint starts afresh, so
    # the same command is safe to run at any moment of the run's life.
    resume = resume and has_ckpt
    if resume:
        ts = runner.shard(load_checkpoint(out_dir, ts))
    for name in ("metrics.csv", "train_log.csv"):
        _drop_rows_after(os.path.join(out_dir, name), int(ts.episode[0]))
    os.makedirs(out_dir, exist_ok=True)
    with open(cfg_path, "w") as f:
        json.dump(config.to_json(), f, indent=2)

    done = int(ts.episode[0])
    n_dev = runner.sharding.mesh.size
    log(f"{config.algorithm}: {config.seeds} seeds x {config.episodes} episodes on {config.env} "
        f"(world {config.world}) -> {out_dir}"
        + (f", seeds sharded over {n_dev} devices" if n_dev > 1 else "")
        + (f" (note: {config.seeds} seeds do not divide over the {jax.local_device_count()} devices, so "
           f"{n_dev} of them run; a multiple of {jax.local_device_count()} seeds uses them all)"
           if n_dev < jax.local_device_count() else "")
        + (f" (resuming at episode {done})" if resume else "")
        + (" (--resume: no checkpoint yet, starting at episode 0)" if requested_resume and not resume else ""))
    t_start, done_start = time.time(), done
    while done < config.episodes:
        n = min(config.eval_every - done % config.eval_every, config.episodes - done)
        # One compiled program per chunk size: eval_every, plus the remainders of odd totals.
        ts, chunk = runner.chunk(ts, n)
        _check_finite(chunk, done)
        done += n
        ev = jax.device_get(runner.evaluate(ts.agent.params, runner.eval_keys(done)))
        chunk = jax.device_get(chunk)
        _append_csv(os.path.join(out_dir, "metrics.csv"), [
            {"episode": done, "seed": s, **{k: float(v[s]) for k, v in ev.items()}} for s in range(config.seeds)])
        _append_csv(os.path.join(out_dir, "train_log.csv"), [
            {"episode": done, "seed": s, **{k: float(np.mean(v[s])) for k, v in chunk.items()}}
            for s in range(config.seeds)])
        save_checkpoint(out_dir, ts)
        rate = (done - done_start) / (time.time() - t_start)
        eta = (config.episodes - done) / max(rate, 1e-9)
        log(f"episode {done:>6}/{config.episodes}  {rate:6.2f} ep/s  ETA {eta / 60:7.1f} min  "
            f"eval goal {ev['goal_rate'].mean():.2f} collision {ev['collision_rate'].mean():.2f} "
            f"timeout {ev['timeout_rate'].mean():.2f} return {ev['return'].mean():8.1f}", flush=True)
    export_policy(os.path.join(out_dir, "policy"), config, ts)
    return ts
