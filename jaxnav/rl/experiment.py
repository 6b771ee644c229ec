"""The host side of training: programs of many episodes with their evaluations inside, logs,
checkpoints, export.

Each compiled program (`Run.train_and_evaluate`) runs `chunk_episodes` episodes (default 1,000)
as blocks of `eval_every` episodes, each followed by its evaluation, and prints the progress line
from inside (`jax.debug.callback`; a one-block program prints on return); the host then writes
the CSV rows and a checkpoint.

`run(config, out_dir, resume)` is what `train.py` calls. The run folder holds
`config.json`, `metrics.csv` (one row per seed per evaluation), `train_log.csv` (per chunk,
per seed), `checkpoint/` (orbax, the full vmapped TrainState) and, at the end, `policy/`
(actor parameters only, what `eval.py` loads).

A sweep (`RunConfig.sweep`, `train.py --sweep actor_lr=1e-4,3e-4`) trains every configuration of
the grid with every seed in the same program: one row per (configuration, seed), configuration
major. Its CSV rows carry `config` (the index) and the swept values before `seed`, and `policy/`
holds one policy folder per configuration, named by its label, listed in `policy/sweep.json`.
"""
from __future__ import annotations

import collections
import csv
import dataclasses
import itertools
import json
import os
import shutil
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
from jax.sharding import NamedSharding, PartitionSpec

import jaxnav
from jaxnav.env import scenarios
from jaxnav.rl import agents, distributed, policies, training


@dataclasses.dataclass
class RunConfig:
    """Everything that defines a run; `hp` holds the agent's hyperparameters."""

    algorithm: str = "tao_td3"
    seeds: int = 10
    episodes: int = 10_000  # per seed (paper)
    env: str = "training"  # a bare name means the latest world version; stored versioned
    eval_every: int = 100  # episodes between evaluations (paper)
    # episodes per compiled program (evaluations inside); None: the multiple of eval_every nearest 1,000 from below
    chunk_episodes: int | None = None
    eval_episodes: int = 30  # random `training` maps per evaluation (paper)
    seed: int = 0  # base seed; seed i uses fold_in(PRNGKey(seed), i)
    hp: dict = dataclasses.field(default_factory=dict)  # HParams overrides
    sweep: dict = dataclasses.field(default_factory=dict)  # tunable setting -> values; the grid x seeds train together

    def __post_init__(self):
        self.env = scenarios.full_name(self.env)  # raises on an unknown scenario

    def settings(self) -> list[dict]:
        """The grid's configurations in order (the last swept setting varies fastest); `[{}]`
        without a sweep."""
        names = list(self.sweep)
        return [dict(zip(names, values)) for values in itertools.product(*(self.sweep[n] for n in names))]

    @property
    def rows(self) -> int:
        """Trained agents: configurations x seeds."""
        return len(self.settings()) * self.seeds

    @property
    def chunk_size(self) -> int:
        """Episodes per compiled program: `chunk_episodes`, by default the largest multiple of
        `eval_every` up to 1,000 (at least one evaluation)."""
        if self.chunk_episodes is not None:
            return self.chunk_episodes
        return max(1, 1000 // self.eval_every) * self.eval_every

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
        if self.chunk_episodes is not None and (isinstance(self.chunk_episodes, bool)
                                                or not isinstance(self.chunk_episodes, int)
                                                or self.chunk_episodes < 1 or self.chunk_episodes % self.eval_every):
            raise ValueError(f"chunk_episodes must be a positive multiple of eval_every ({self.eval_every}), "
                             f"got {self.chunk_episodes!r}")
        self.hparams()  # raises on bad hyperparameters
        self._validate_sweep()

    def _validate_sweep(self) -> None:
        if not isinstance(self.sweep, dict):
            raise ValueError(f"sweep must map settings to lists of values, got {self.sweep!r}")
        allowed = agents.TUNABLE_BY_ALGORITHM[self.algorithm]
        for name, values in self.sweep.items():
            if name not in allowed:
                raise ValueError(f"sweep: {name!r} is not a tunable setting of {self.algorithm}; "
                                 f"allowed: {', '.join(allowed)} "
                                 "(sizes and structure cannot vary inside one program: train them as separate runs)")
            if name in self.hp:
                raise ValueError(f"sweep: {name} is also set as a hyperparameter ({self.hp[name]}); "
                                 "give it in one place")
            if not isinstance(values, (list, tuple)) or not values:
                raise ValueError(f"sweep: {name} needs a non-empty list of values, got {values!r}")
            if len(set(values)) != len(values):
                raise ValueError(f"sweep: {name} lists a value twice: {list(values)}")
            for value in values:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValueError(f"sweep: {name} values must be numbers, got {value!r}")
                self.hparams({name: value})  # raises naming the setting and its allowed range

    def hparams(self, setting: dict | None = None) -> agents.HParams:
        """The agent's settings: `hp` with one configuration of the sweep (default: none)."""
        return agents.HParams(algorithm=self.algorithm, **self.hp, **(setting or {}))

    def row_hparams(self) -> agents.HParams:
        """Every row's settings stacked (`agents.stack_hparams`), leaves (rows,)."""
        return agents.stack_hparams([self.hparams(s) for s in self.settings() for _ in range(self.seeds)])

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def label(setting: dict) -> str:
    """A configuration's name, e.g. `actor_lr=0.0001,critic_lr=0.0003` (its policy folder)."""
    return ",".join(f"{name}={float(value)!r}" for name, value in setting.items())  # shortest exact: unique


def seed_keys(config: RunConfig) -> jax.Array:
    """(rows, 2): seed i uses fold_in(PRNGKey(seed), i) in every configuration, so that a
    configuration's seeds are those of a plain run with its settings."""
    base = jax.random.PRNGKey(config.seed)
    keys = jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.arange(config.seeds))
    return jnp.tile(keys, (len(config.settings()), 1))


class Programs:
    """The jitted programs of one static structure (the agent's static settings, the scenario,
    the evaluation's size, the seeds and their devices), shared by every `Run` with it: a sweep of
    runs, or a resumed run, traces each program once per process. Tunable settings are traced
    rows, so runs that differ only in them share the programs; `progress` is the host's reporter
    of whichever run called last (runs call one at a time)."""

    def __init__(self, hp: agents.HParams, env_name: str, world: str, eval_episodes: int, seeds: int,
                 sharding: NamedSharding):
        self.seeds, self.sharding = seeds, sharding
        env, params = jaxnav.make(env_name)
        # In-training evaluation on `training` of the run's own world version.
        _, eval_params = jaxnav.make(f"training-{world}", env=env)
        self.trainer = training.make_train(hp, env, params, eval_params, eval_episodes)
        each, tr = self._each, self.trainer
        self.init = jax.jit(each(tr.init))
        self.chunk = jax.jit(lambda ts, n, hp: each(lambda ts, hp: tr.train_chunk(ts, n, hp))(ts, hp),
                             static_argnums=1)
        self.blocks = jax.jit(self._train_and_evaluate, static_argnums=(3, 4))
        self.progress: Callable[[int, dict], None] | None = None

    def _each(self, fn):
        """`fn` vmapped over rows, each device running its own rows (devices never wait for each other)."""
        return distributed.on_each_device(jax.vmap(fn), self.sharding)

    def _train_and_evaluate(self, ts, hp, keys, blocks: int, block: int):
        """`blocks` x (`block` episodes, then an evaluation on keys[b]) in one program; after each
        evaluation the host's `progress` sees the rows' mean rates (no host round trip)."""
        each, tr, seeds = self._each, self.trainer, self.seeds
        chunk = each(lambda ts, hp: tr.train_chunk(ts, block, hp))
        evaluate = each(tr.evaluate)

        def one(ts, key):
            ts, log = chunk(ts, hp)
            ev = evaluate(ts.agent.params, key)
            if _prints_inside(blocks):
                jax.debug.callback(self.report, ts.episode.min(), _summary(ev, seeds))
            return ts, (log, ev)

        ts, (log, ev) = jax.lax.scan(one, ts, keys)
        # log: (blocks, rows, block) -> (rows, blocks * block), as `chunk` gives it
        return ts, jax.tree.map(lambda x: jnp.moveaxis(x, 0, 1).reshape(x.shape[1], -1), log), ev

    def report(self, episode, summary) -> None:
        if self.progress is not None:
            self.progress(int(episode), {k: np.asarray(v) for k, v in summary.items()})


_PROGRAMS: collections.OrderedDict[tuple, Programs] = collections.OrderedDict()
_PROGRAMS_KEPT = 8  # the most recently used structures; older ones are dropped with their executables


def programs_for(config: RunConfig, hp: agents.HParams, sharding: NamedSharding) -> Programs:
    """The shared `Programs` of `config`'s static structure: `hp`'s static fields (its tree
    structure, not its tunable values), the scenario, the evaluation's size, the seeds and their
    devices. Built on first use."""
    key = (jax.tree.structure(hp), config.env, config.world, config.eval_episodes, config.seeds, sharding)
    if key in _PROGRAMS:
        _PROGRAMS.move_to_end(key)
    else:
        _PROGRAMS[key] = Programs(hp, config.env, config.world, config.eval_episodes, config.seeds, sharding)
        while len(_PROGRAMS) > _PROGRAMS_KEPT:
            _PROGRAMS.popitem(last=False)
    return _PROGRAMS[key]


class Run:
    """One config's training: its settings as traced rows on the devices, and the compiled
    programs of its static structure (`Programs`, shared by runs of the same structure)."""

    def __init__(self, config: RunConfig, devices=None):
        config.validate()
        self.config = config
        self.sharding = distributed.seed_sharding(config.rows, devices)
        # The first row's settings, not the bare defaults: a setting whose default is None
        # (target_entropy) is a pytree leaf only once given, and the rows must match this tree.
        self.hp = config.hparams(config.settings()[0])
        # Every run, sweep or not, passes its settings as traced rows: one code path.
        self.row_hp = self.shard(config.row_hparams())
        self.programs = programs_for(config, self.hp, self.sharding)
        self.trainer = self.programs.trainer

    @property
    def progress(self) -> Callable[[int, dict], None] | None:
        """Called by the program after each evaluation (see `run`)."""
        return self.programs.progress

    @progress.setter
    def progress(self, fn: Callable[[int, dict], None] | None) -> None:
        self.programs.progress = fn

    def report_on_return(self, episode: int, ev: dict) -> None:
        """The progress of a one-block program, from its evaluation `ev` {name: (1, rows)} on the
        host: the program ends with that evaluation, so the line comes at the same moment as from
        inside, and the program holds no host callback, which JAX's persistent compilation cache
        refuses to keep (so restarts and repeated runs with `chunk_episodes == eval_every` reuse it)."""
        self.programs.report(episode, _summary({k: v[0] for k, v in ev.items()}, self.config.seeds))

    def train_and_evaluate(self, ts: training.TrainState, first_episode: int, blocks: int, block: int
                           ) -> tuple[training.TrainState, dict, dict]:
        """From episode `first_episode`: `blocks` x (`block` episodes, evaluation) in one program
        -> ts, log {name: (rows, blocks * block)}, evaluations {name: (blocks, rows)}."""
        keys = jnp.stack([self.eval_keys(first_episode + (b + 1) * block) for b in range(blocks)])
        keys = distributed.place(keys, NamedSharding(self.sharding.mesh, PartitionSpec(None, *self.sharding.spec)))
        return self.programs.blocks(ts, self.row_hp, keys, blocks, block)

    def shard(self, tree) -> Any:
        """Place every leaf's seed axis on the devices (jit keeps the placement); every process
        passes the same host values and keeps its own rows."""
        return distributed.place(tree, self.sharding)

    def initial_state(self) -> training.TrainState:
        return self.programs.init(self.shard(seed_keys(self.config)), self.row_hp)

    def chunk(self, ts: training.TrainState, num_episodes: int) -> tuple[training.TrainState, dict]:
        """`num_episodes` more episodes of every row -> ts, log {name: (rows, num_episodes)}."""
        return self.programs.chunk(ts, num_episodes, self.row_hp)

    def eval_keys(self, episode: int) -> jax.Array:
        """(rows, 2), on the host: the same maps for every row at a given evaluation, independent
        of the training keys."""
        key = jax.random.fold_in(jax.random.PRNGKey(10_000 + self.config.seed), episode)
        return jnp.broadcast_to(key, (self.config.rows, *key.shape))

    def row_tags(self) -> list[dict]:
        """Per row, what its CSV rows start with after `episode`: the configuration (sweeps
        only) and the seed."""
        settings, seeds = self.config.settings(), self.config.seeds
        tag = (lambda c: {}) if not self.config.sweep else (lambda c: {"config": c, **settings[c]})
        return [{**tag(r // seeds), "seed": r % seeds} for r in range(self.config.rows)]


def _prints_inside(blocks: int) -> bool:
    """Whether a program of `blocks` evaluations prints its progress from inside; a one-block
    program reports on return instead (`Run.report_on_return`)."""
    return blocks > 1


def _summary(ev: dict, seeds: int) -> dict:
    """The progress line's figures from one evaluation {name: (rows,)}: means over the rows, and
    the goal rate per configuration (jax or numpy arrays)."""
    summary = {k: v.mean() for k, v in ev.items()}
    summary["goal_by_config"] = ev["goal_rate"].reshape(-1, seeds).mean(1)
    return summary


def save_checkpoint(out_dir: str, ts: training.TrainState) -> None:
    """Write the new checkpoint beside the old one and swap by renames, so that a stop at any
    moment leaves one complete checkpoint (`checkpoint/` or, mid-swap, `checkpoint.old/`)."""
    path = os.path.abspath(os.path.join(out_dir, "checkpoint"))
    tmp, old = path + ".tmp", path + ".old"
    if distributed.is_main() and os.path.exists(tmp):
        shutil.rmtree(tmp)
    distributed.barrier("checkpoint-start")
    ckpt = ocp.StandardCheckpointer()  # with several processes, each writes its own rows
    ckpt.save(tmp, ts)
    ckpt.wait_until_finished()
    distributed.barrier("checkpoint-written")
    if distributed.is_main():
        if os.path.exists(path):
            if os.path.exists(old):
                shutil.rmtree(old)
            os.rename(path, old)
        os.rename(tmp, path)
        if os.path.exists(old):
            shutil.rmtree(old)
    distributed.barrier("checkpoint-swapped")


def load_checkpoint(out_dir: str, like: training.TrainState) -> training.TrainState:
    path = os.path.abspath(os.path.join(out_dir, "checkpoint"))
    if not os.path.isdir(path) and os.path.isdir(path + ".old"):
        path = path + ".old"  # stopped between the two renames of save_checkpoint
    if not os.path.isdir(path):
        raise FileNotFoundError(f"--resume: no checkpoint in {out_dir}")
    return ocp.StandardCheckpointer().restore(path, like)


def drop_rows_after(path: str, last: int, key: str = "episode") -> None:
    """Forget CSV rows whose `key` column is past `last`, the checkpoint's (rows logged before a
    stop could save the next one), and a last row cut short by a stop in the middle of writing
    it; no rows at all before any checkpoint."""
    if not os.path.exists(path):
        return
    with open(path, newline="") as f:
        text = f.read()
    rows = list(csv.DictReader(text.splitlines()))
    complete = lambda r: None not in r and all(v not in (None, "") for v in r.values())
    kept = [r for r in rows if complete(r) and int(r[key]) <= last]
    if not kept:
        os.remove(path)
    elif len(kept) != len(rows) or not text.endswith("\n"):
        with open(path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(kept)


def export_policy(path: str, config: RunConfig, ts: training.TrainState) -> str:
    """What acting needs, for every seed (`policies.policy_params`), into the folder `path`; a
    sweep writes one such folder per configuration, `path/LABEL`, listed in `path/sweep.json`."""
    stacked = policies.policy_params(distributed.to_host(ts.agent.params), config.hparams())
    meta = {"episodes": int(distributed.to_host(ts.episode)[0]), "seeds": config.seeds, "env": config.env,
            "world": config.world}
    if not distributed.is_main():
        return path
    if not config.sweep:
        policies.save_policies(path, stacked, config.hp, config.algorithm, meta)
        return path
    listing = []
    for c, setting in enumerate(config.settings()):
        rows = slice(c * config.seeds, (c + 1) * config.seeds)
        policies.save_policies(os.path.join(path, label(setting)), jax.tree.map(lambda x: x[rows], stacked),
                                 {**config.hp, **setting}, config.algorithm, {**meta, "sweep": setting})
        listing.append({"config": c, "label": label(setting), "setting": setting})
    with open(os.path.join(path, "sweep.json"), "w") as f:
        json.dump({"algorithm": config.algorithm, "sweep": config.sweep, "configs": listing}, f, indent=2)
    return path


def append_csv(path: str, rows: list[dict]) -> None:
    """Append `rows` (one dict a row, its keys the columns) to the CSV at `path`, the header first
    if the file is new."""
    new = not os.path.exists(path)
    with open(path, "a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        if new:
            writer.writeheader()
        writer.writerows(rows)


def _next_chunk(config: RunConfig, done: int) -> tuple[int, int]:
    """(blocks, block) of the next program from episode `done`: whole `eval_every` blocks up to
    the next multiple of `config.chunk_size` (or the end); a block that ends an evaluation interval
    cut short (the last of an odd total, or after a resume of a run whose total was extended)
    runs alone, so that every program holds blocks of one size."""
    to_eval = config.eval_every - done % config.eval_every
    left = config.episodes - done
    if to_eval != config.eval_every or left < config.eval_every:
        return 1, min(to_eval, left)
    end = min((done // config.chunk_size + 1) * config.chunk_size, config.episodes)
    return (end - done) // config.eval_every, config.eval_every


def _check_finite(log: dict, first_episode: int, tags: list[dict]) -> None:
    """Raise with the first episode and seed (and configuration) whose loss is not finite."""
    for name in ("critic_loss", "actor_loss"):
        values = np.asarray(log[name])  # (rows, episodes)
        bad = ~np.isfinite(values)
        if bad.any():
            row, ep = np.argwhere(bad)[0]
            tag = dict(tags[row])
            where = f"seed {tag.pop('seed')}" + (
                f" of config {tag.pop('config')} ({label(tag)})" if "config" in tag else "")
            raise FloatingPointError(f"{name} is not finite at episode {first_episode + ep + 1}, {where}")


def run(config: RunConfig, out_dir: str, resume: bool = False, log=print,
        runner: Run | None = None) -> training.TrainState:
    """Train (or resume) into `out_dir`; evaluate every `eval_every` episodes; export at the end.

    `resume=True` continues from the checkpoint, or starts at episode 0 when there is none yet (a
    run stopped before its first checkpoint); either way it refuses a folder trained with other
    settings."""
    has_ckpt = _has_checkpoint(out_dir)
    _check_folder(config, out_dir, resume, has_ckpt)
    runner = Run(config) if runner is None else runner
    _check_processes_agree(config, out_dir, resume)
    log = log if distributed.is_main() else (lambda *a, **k: None)
    # A requeued job repeats its command: `--resume` before the first checkpoint starts afresh, so
    # the same command is safe to run at any moment of the run's life.
    resumed = resume and has_ckpt
    ts = _starting_state(runner, out_dir, resumed)
    done = int(distributed.to_host(ts.episode)[0])
    _prepare_folder(config, out_dir, done)
    log(_start_line(config, out_dir, runner, done, resumed, resume))
    ts = _train_chunks(config, out_dir, runner, ts, done, log)
    export_policy(os.path.join(out_dir, "policy"), config, ts)
    return ts


def _has_checkpoint(out_dir: str) -> bool:
    return any(os.path.isdir(os.path.join(out_dir, c)) for c in ("checkpoint", "checkpoint.old"))


def _check_folder(config: RunConfig, out_dir: str, resume: bool, has_ckpt: bool) -> None:
    """Refuse a folder that holds another run: with `resume`, one trained with other settings (or
    a checkpoint without its config.json); without, any checkpoint."""
    cfg_path = os.path.join(out_dir, "config.json")
    if resume and os.path.exists(cfg_path):
        with open(cfg_path) as f:
            saved = RunConfig.from_json(json.load(f)).to_json()
        free = ("episodes", "chunk_episodes")  # neither changes what the episodes so far were
        saved_cmp = {k: v for k, v in saved.items() if k not in free}
        mine = {k: v for k, v in json.loads(json.dumps(config.to_json())).items() if k not in free}
        if saved_cmp != mine:
            diff = sorted(k for k in set(saved_cmp) | set(mine) if saved_cmp.get(k) != mine.get(k))
            raise ValueError(f"--resume: {out_dir} was trained with other settings (differ: {', '.join(diff)})")
    elif resume and has_ckpt:
        raise FileNotFoundError(f"--resume: {out_dir} has a checkpoint but no config.json (not a run folder)")
    elif not resume and has_ckpt:
        raise FileExistsError(f"{out_dir} already holds a run; use --resume or another --out")


def _check_processes_agree(config: RunConfig, out_dir: str, resume: bool) -> None:
    """Raise unless every process was started with the same settings and folder."""
    distributed.check_same(json.dumps(config.to_json(), sort_keys=True) + f"|{out_dir}|{resume}", "run settings")
    distributed.barrier("settings-read")  # every process has read the folder before process 0 writes it


def _starting_state(runner: Run, out_dir: str, resumed: bool) -> training.TrainState:
    """The fresh state, or with `resumed` the checkpoint's."""
    ts = runner.initial_state()
    if resumed:
        ts = load_checkpoint(out_dir, ts)  # orbax restores onto ts's own sharding
    return ts


def _prepare_folder(config: RunConfig, out_dir: str, done: int) -> None:
    """The CSVs cut back to episode `done` and the config written (process 0), then every process waits."""
    if distributed.is_main():
        for name in ("metrics.csv", "train_log.csv"):
            drop_rows_after(os.path.join(out_dir, name), done)
        os.makedirs(out_dir, exist_ok=True)
        with open(os.path.join(out_dir, "config.json"), "w") as f:
            json.dump(config.to_json(), f, indent=2)
    distributed.barrier("folder-ready")


def _start_line(config: RunConfig, out_dir: str, runner: Run, done: int, resumed: bool, requested: bool) -> str:
    """What the run trains where, on how many devices and processes, and from which episode."""
    n_dev = runner.sharding.mesh.size
    n_configs = len(config.settings())
    return (f"{config.algorithm}: " + (f"{n_configs} configurations x " if config.sweep else "")
            + f"{config.seeds} seeds x {config.episodes} episodes on {config.env} "
            f"(world {config.world}) -> {out_dir}"
            + (f", seeds sharded over {n_dev} devices" if n_dev > 1 else "")
            + (f" (note: {config.rows} {'rows' if config.sweep else 'seeds'} do not divide over the "
               f"{jax.device_count()} devices, so {n_dev} of them run; a multiple of "
               f"{jax.device_count()} {'rows (configurations x seeds)' if config.sweep else 'seeds'} uses them all)"
               if n_dev < jax.device_count() else "")
            + (f", {jax.process_count()} processes" if jax.process_count() > 1 else "")
            + (f" (resuming at episode {done})" if resumed else "")
            + (" (--resume: no checkpoint yet, starting at episode 0)" if requested and not resumed else ""))


def _train_chunks(config: RunConfig, out_dir: str, runner: Run, ts: training.TrainState, done: int,
                  log) -> training.TrainState:
    """From episode `done` to `config.episodes`, program by program: each program's rows logged and
    a checkpoint saved before the next; the progress line after each evaluation."""
    tags = runner.row_tags()
    runner.progress = _progress(config, done, log)
    try:
        while done < config.episodes:
            blocks, block = _next_chunk(config, done)
            ts_next, chunk, ev = runner.train_and_evaluate(ts, done, blocks, block)
            chunk, ev = distributed.to_host(chunk), distributed.to_host(ev)
            if not _prints_inside(blocks):
                runner.report_on_return(done + block, ev)
            _check_finite(chunk, done, tags)  # before anything of this chunk is kept
            ts = ts_next
            if distributed.is_main():
                _log_rows(out_dir, tags, done, blocks, block, chunk, ev)
            done += blocks * block
            save_checkpoint(out_dir, ts)
    finally:
        runner.progress = None
    return ts


def _progress(config: RunConfig, done_start: int, log) -> Callable[[int, dict], None]:
    """The progress line's printer, `progress(episode, summary)`, timing from now and episode `done_start`."""
    t_start = time.time()

    def progress(episode, summary):  # after each evaluation: from inside the program, or on its return
        rate = (episode - done_start) / (time.time() - t_start)
        eta = (config.episodes - episode) / max(rate, 1e-9)
        log(f"episode {episode:>6}/{config.episodes}  {rate:6.2f} ep/s  ETA {eta / 60:7.1f} min  "
            f"eval goal {summary['goal_rate']:.2f} collision {summary['collision_rate']:.2f} "
            f"timeout {summary['timeout_rate']:.2f} return {summary['return']:8.1f}"
            + (f"  goal by config {' '.join(f'{g:.2f}' for g in summary['goal_by_config'])}" if config.sweep else ""),
            flush=True)

    return progress


def _log_rows(out_dir: str, tags: list[dict], done: int, blocks: int, block: int, chunk: dict, ev: dict) -> None:
    """One program's CSV rows from episode `done`: per evaluation block and row, the evaluation
    (metrics.csv) and the mean of the block's training log (train_log.csv)."""
    for b in range(blocks):
        episode = done + (b + 1) * block
        logged = slice(b * block, (b + 1) * block)
        append_csv(os.path.join(out_dir, "metrics.csv"), [
            {"episode": episode, **tag, **{k: float(v[b, r]) for k, v in ev.items()}}
            for r, tag in enumerate(tags)])
        append_csv(os.path.join(out_dir, "train_log.csv"), [
            {"episode": episode, **tag, **{k: float(np.mean(v[r, logged])) for k, v in chunk.items()}}
            for r, tag in enumerate(tags)])
