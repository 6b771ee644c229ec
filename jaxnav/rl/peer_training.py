"""Train agents of another JAX library (rejax) on jaxnav, all seeds at once, in checkpointed chunks.

    config = PeerConfig(agent="ppo", env="training-v2", seeds=10)
    train(config, "runs/peers/ppo")            # resumes from runs/peers/ppo/checkpoint if there is one

The library's own `train(train_state=...)` is called chunk after chunk, every seed under `vmap`
and the seeds sharded over the host's devices; the state is checkpointed after each chunk
(orbax, as `jaxnav.rl.experiment` does), so a stopped run resumes to the same result. The env is
wrapped in `jaxnav.env.wrappers.EpisodeStatistics` (and `ObservationWindow` for the window
agents), which changes nothing the agent sees and yields the learning curve: the goal, collision
and timeout rates of the training episodes (sampled actions) that ended in each `log_every`
environment steps. At each step count of `budgets` the policy is exported as a peer policy
folder (`jaxnav.rl.peers`), which jaxnav flies without rejax.

Needs rejax (`pip install -e '.[peers]'`); in jaxnav only the command `jaxnav.cli.peer_agents` imports it.
"""
from __future__ import annotations

import csv
import dataclasses
import importlib.metadata
import json
import os
import time
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import rejax

import jaxnav
from jaxnav.env import scenarios
from jaxnav.env.navenv import EnvParams
from jaxnav.env.wrappers import EpisodeStatistics, ObservationWindow
from jaxnav.rl import distributed, experiment, networks, peers

# Each agent: the rejax algorithm, the peer network its actor is, and the window (None: the
# present observation alone). `ppo_window` is PPO on the stacked window: memory without recurrence.
AGENTS = {
    "ppo": ("PPO", "gaussian_mlp", None),
    "ppo_window": ("PPO", "gaussian_mlp", "history"),
    "ppo_tao": ("PPO", "tao_gaussian", "history"),
    "rejax_sac": ("SAC", "squashed_gaussian_mlp", None),  # named apart from jaxnav's own sac and td3
    "rejax_td3": ("TD3", "deterministic_mlp", None),
}

# The settings that differ from rejax 0.1.3's defaults, and why (every other setting is rejax's
# default, recorded in config.json as `rejax_settings`). PPO's four batch settings are those of
# issue 38's one-seed trial (0.915 goal on training-v2 after 20M steps, 9.1 min), taken as they
# were, not tuned here.
PPO_SETTINGS = {
    "num_envs": 256,  # rejax: 64. The trial's; many cheap env steps per update
    "num_steps": 128,  # rejax: 64. 256 x 128 = 32,768 steps per update
    "num_epochs": 4,  # rejax: 8. The trial's; fewer passes over a 4x larger batch
    "num_minibatches": 8,  # rejax: 16. 4,096 transitions a minibatch
    "learning_rate": 3e-4,  # rejax's default, stated
    "normalize_observations": True,  # rejax: False. Beam ranges and the goal distance differ in scale
    "agent_kwargs": {"hidden_layer_sizes": (64, 64), "activation": "swish"},  # rejax's defaults, stated
}
SAC_SETTINGS = {
    "num_envs": 16,  # rejax: 1. One gradient step per step of all 16 (TD3: its actor every second)
    "buffer_size": 1_000_000,  # rejax: 131,072; the paper's agents keep 10^6 transitions too
    "fill_buffer": 10_000,  # rejax: 2,048
    "batch_size": 256,  # rejax's default, stated
    "learning_rate": 3e-4,  # rejax's default, stated
    "normalize_observations": True,  # rejax: False, as for PPO
    # rejax: (64, 64) swish; the paper's MLP width
    "agent_kwargs": {"hidden_layer_sizes": (256, 256), "activation": "relu"},
}
TD3_SETTINGS = dict(SAC_SETTINGS)
# TAO-TD3's encoder (SPEC §6: a feature MLP on each observation of the window, an LSTM over the
# rows, its last hidden state) as PPO's actor and, separately, its critic: PPO keeps two train
# states, so there is no critic-trained backbone shared with the actor as in TAO-TD3.
TAO_BACKBONE = {"feature_sizes": (128, 64), "lstm_size": 64}
PPO_TAO_SETTINGS = {**PPO_SETTINGS,  # PPO's settings; only the networks differ (the agent's point)
                    "agent_kwargs": {"hidden_layer_sizes": TAO_BACKBONE["feature_sizes"], "activation": "leaky_relu",
                                     "lstm_size": TAO_BACKBONE["lstm_size"]}}
SETTINGS = {"ppo": PPO_SETTINGS, "ppo_window": PPO_SETTINGS, "ppo_tao": PPO_TAO_SETTINGS, "rejax_sac": SAC_SETTINGS,
            "rejax_td3": TD3_SETTINGS}


# Not `networks.gaussian_log_prob`: the same density, rounded otherwise, and the committed
# `ppo_tao` runs were trained with this one, so main resumes them to their own result.
def _gaussian_log_prob(mean, log_std, action):
    return jnp.sum(-0.5 * ((action - mean) / jnp.exp(log_std)) ** 2 - log_std - 0.5 * jnp.log(2 * jnp.pi), axis=-1)


class TaoGaussianPolicy(nn.Module):
    """PPO's actor on TAO-TD3's encoder: window (B, H, obs_dim) -> `networks.Backbone` -> a
    Gaussian with a state-independent log std (rejax's `GaussianPolicy` head), with the methods
    rejax's PPO calls (`act`, `action_log_prob`, `log_prob_entropy`)."""

    action_dim: int
    feature_sizes: tuple[int, ...]
    lstm_size: int

    def setup(self) -> None:
        self.backbone = networks.Backbone(recurrent=True, feature_sizes=self.feature_sizes, lstm_size=self.lstm_size)
        self.action_mean = nn.Dense(self.action_dim)
        self.action_log_std = self.param("action_log_std", nn.initializers.zeros, (self.action_dim,))

    def _mean(self, obs):
        return self.action_mean(self.backbone(obs))

    def __call__(self, obs, rng) -> tuple[jax.Array, jax.Array, jax.Array]:
        action, log_prob = self.action_log_prob(obs, rng)
        return action, log_prob, jnp.broadcast_to(self._entropy(), log_prob.shape)

    def _entropy(self):
        return jnp.sum(self.action_log_std + 0.5 * jnp.log(2 * jnp.pi * jnp.e))

    def act(self, obs, rng) -> jax.Array:
        return jnp.clip(self(obs, rng)[0], -1.0, 1.0)

    def action_log_prob(self, obs, rng) -> tuple[jax.Array, jax.Array]:
        mean = self._mean(obs)
        action = mean + jnp.exp(self.action_log_std) * jax.random.normal(rng, mean.shape)
        return action, _gaussian_log_prob(mean, self.action_log_std, action)

    def log_prob_entropy(self, obs, action) -> tuple[jax.Array, jax.Array]:
        log_prob = _gaussian_log_prob(self._mean(obs), self.action_log_std, action)
        return log_prob, jnp.broadcast_to(self._entropy(), log_prob.shape)


class TaoValue(nn.Module):
    """PPO's critic on its own TAO-TD3 encoder: window (B, H, obs_dim) -> value (B,)."""

    feature_sizes: tuple[int, ...]
    lstm_size: int

    @nn.compact
    def __call__(self, obs) -> jax.Array:
        h = networks.Backbone(recurrent=True, feature_sizes=self.feature_sizes, lstm_size=self.lstm_size)(obs)
        return nn.Dense(1)(h).squeeze(-1)


HISTORY = peers.HISTORY  # PeerConfig's default window, the paper's H
MAX_STEPS = 2**31  # rejax's global_step is int32


@dataclasses.dataclass(frozen=True)
class PeerConfig:
    """One run: `seeds` seeds of `agent` trained on `env` for `total_steps` environment steps
    each. `log_every` steps between learning-curve rows, `chunk_logs` rows per checkpointed
    chunk; `budgets` (multiples of the chunk) are where policies are exported."""

    agent: str = "ppo"
    env: str = "training-v2"
    seeds: int = 10
    seed: int = 0
    total_steps: int = 52_428_800  # 100 rows of 2^19 steps
    log_every: int = 524_288  # 2^19 environment steps a row: 16 PPO updates of 256 x 128
    chunk_logs: int = 5  # 2.6M steps a chunk
    budgets: tuple[int, ...] = (5_242_880, 20_971_520, 52_428_800)  # the PPO ladder: 10, 40 and 100 rows
    history: int = HISTORY  # the window of `ppo_window` and `ppo_tao` (the paper's H)

    def __post_init__(self):
        if self.agent not in AGENTS:
            raise ValueError(f"agent must be one of {', '.join(AGENTS)}, got {self.agent!r}")
        # versioned, so that the policy files name their world ("training" is today's world's)
        object.__setattr__(self, "env", scenarios.full_name(self.env))
        for name in ("seeds", "total_steps", "log_every", "chunk_logs", "history"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {getattr(self, name)!r}")
        if self.total_steps >= MAX_STEPS:
            raise ValueError(f"total_steps must be below 2^31 = {MAX_STEPS:,} (rejax counts steps in int32), "
                             f"got {self.total_steps:,}")
        if AGENTS[self.agent][2] is None and self.history != HISTORY:
            raise ValueError(f"history is the window of ppo_window and ppo_tao; {self.agent} reads the present "
                             f"observation alone, so leave history at {HISTORY}, got {self.history!r}")
        chunk = self.chunk_steps
        if self.total_steps % chunk:
            raise ValueError(f"total_steps ({self.total_steps}) must be a multiple of log_every x chunk_logs ({chunk})")
        bad = [b for b in self.budgets if b % chunk or not 0 < b <= self.total_steps]
        if bad:
            raise ValueError(f"budgets {bad} must be multiples of {chunk} in (0, total_steps]")
        if self.log_every % self.update_steps:
            raise ValueError(f"log_every ({self.log_every}) must be a multiple of one update's steps "
                             f"({self.update_steps})")

    @property
    def update_steps(self) -> int:
        """Environment steps per seed of one rejax training iteration: PPO's rollout (envs x
        steps), SAC's step of all envs, TD3's `policy_delay` (rejax's default unless set) such steps."""
        settings = self.settings()
        unit = settings.get("num_envs", 1) * settings.get("num_steps", 1)
        if AGENTS[self.agent][0] != "TD3":
            return unit
        default = {f.name: f.default for f in dataclasses.fields(rejax.TD3)}["policy_delay"]
        return unit * settings.get("policy_delay", default)

    @property
    def chunk_steps(self) -> int:
        return self.log_every * self.chunk_logs

    @property
    def window(self) -> int:
        """The observations the agent's network reads: `history` for a window agent, else 1."""
        return self.history if AGENTS[self.agent][2] == "history" else 1

    def settings(self) -> dict:
        return json.loads(json.dumps(SETTINGS[self.agent]))  # a deep copy, tuples as lists

    @classmethod
    def for_agent(cls, agent: str, **changes) -> PeerConfig:
        """The committed run of `agent` (the defaults, changed by `RUNS`); `changes` as in
        `dataclasses.replace`."""
        return cls(agent=agent, **{**RUNS.get(agent, {}), **changes})


def run_config(agent: str, env: str = "training-v2", seeds: int = 10, steps: int | None = None) -> PeerConfig:
    """The committed run of `agent` on `env`, to `steps` environment steps per seed (None: the
    top of its ladder); its policies are exported at the ladder's rungs up to `steps`, and at
    `steps` itself."""
    ladder = PeerConfig.for_agent(agent)
    steps = ladder.total_steps if steps is None else steps
    budgets = tuple(sorted({b for b in ladder.budgets if b <= steps} | {steps}))
    return PeerConfig.for_agent(agent, env=env, seeds=seeds, total_steps=steps, budgets=budgets)


# rejax's SAC and TD3 spend most of their time in gradient steps, about 38x and 31x PPO's time
# per environment step (bench/peer_throughput.py; results/peers_plan.md). Their budget is the data
# jaxnav's own SAC and TD3 get by the paper's protocol (1.12M and 1.19M steps per seed over 10,000
# episodes, results/runs/v2): 2^20 steps per seed, in chunks of 131,072 steps.
OFF_POLICY = ("rejax_sac", "rejax_td3")
OFF_POLICY_LADDER = {"total_steps": 1_048_576, "log_every": 32_768, "chunk_logs": 4, "budgets": (1_048_576,)}
# Where an agent's committed run differs from PeerConfig's defaults. `ppo_tao` checkpoints every
# row (2^19 steps, about 22 min for its four seeds rather than 1.8 h), so that a stop loses less;
# the chunking changes no result (tests/test_peers.py).
RUNS = {"ppo_tao": {"chunk_logs": 1}, **{agent: OFF_POLICY_LADDER for agent in OFF_POLICY}}


def make_env(config: PeerConfig) -> tuple[EpisodeStatistics, EnvParams]:
    """The wrapped env and its params: `EpisodeStatistics` outermost, over the window if any."""
    env, params = jaxnav.make(config.env)
    if config.window > 1:
        env = ObservationWindow(env, config.window)
    return EpisodeStatistics(env), params


def make_algo(config: PeerConfig) -> rejax.Algorithm:
    """The rejax algorithm of `config`, training one chunk per call of its `train` and reading the
    episode totals (its "evaluation") every `log_every` steps."""
    env, params = make_env(config)
    settings = config.settings()
    kwargs = settings.pop("agent_kwargs")
    kwargs["hidden_layer_sizes"] = tuple(kwargs["hidden_layer_sizes"])
    lstm_size = kwargs.pop("lstm_size", None)
    name = AGENTS[config.agent][0]
    cls = getattr(rejax, name)
    # rejax 0.1.3 reads the widths only for PPO: SAC takes them from a top-level setting and
    # ignores agent_kwargs' (silently: the policy file would then name widths it does not have),
    # and TD3 takes actor_kwargs and critic_kwargs and fixes 64 x 64 (passing widths is a
    # TypeError). So SAC and TD3 get the activation, and their modules are cloned with the widths.
    activation = {"activation": kwargs["activation"]}
    net_kwargs = ({"actor_kwargs": activation, "critic_kwargs": dict(activation)} if name == "TD3"
                  else {"agent_kwargs": kwargs})
    algo = cls.create(env=env, env_params=params, total_timesteps=config.chunk_steps,
                      eval_freq=config.log_every, skip_initial_evaluation=True, **net_kwargs, **settings)
    sizes = kwargs["hidden_layer_sizes"]
    if name in ("SAC", "TD3"):
        algo = algo.replace(actor=algo.actor.clone(hidden_layer_sizes=sizes),
                            critic=algo.critic.clone(hidden_layer_sizes=sizes))
    if AGENTS[config.agent][1] == "tao_gaussian":  # rejax keeps its modules as fields, replaceable
        actor = TaoGaussianPolicy(env.action_space(params).shape[0], sizes, lstm_size)
        algo = algo.replace(actor=actor, critic=TaoValue(sizes, lstm_size))
    return algo.replace(eval_callback=lambda algo, ts, rng: _totals(ts.env_state))


def _totals(env_state):
    """Episode totals summed over the vectorised envs, their last axis (`EpisodeStatistics`'s
    state is outermost): (num_envs,) inside a seed's program, (S, num_envs) for a stacked state."""
    return jax.tree.map(lambda x: x.sum(-1), dataclasses.asdict(env_state.totals))


def rejax_settings(algo) -> dict:
    """Every setting of a rejax algorithm that is a plain value (what config.json records)."""
    out = {}
    for f in dataclasses.fields(algo):
        value = getattr(algo, f.name)
        if isinstance(value, (bool, int, float, str)) or (hasattr(value, "shape") and np.ndim(value) == 0):
            out[f.name] = value.item() if hasattr(value, "item") else value
    return out


class Runner:
    """The compiled programs of one config: `init(key) -> state (S, ...)` and `chunk(state) ->
    (state, totals (S, chunk_logs))`, the seeds sharded over the devices."""

    def __init__(self, config: PeerConfig, devices=None):
        self.config = config
        self.algo = make_algo(config)
        self.sharding = distributed.seed_sharding(config.seeds, devices)
        algo = self.algo
        self._init = jax.jit(jax.vmap(algo.init_state), out_shardings=self.sharding)
        chunk = jax.vmap(lambda ts: algo.train(train_state=ts))
        self._chunk = jax.jit(distributed.on_each_device(chunk, self.sharding))

    def seed_keys(self) -> jax.Array:
        return jax.random.split(jax.random.PRNGKey(self.config.seed), self.config.seeds)

    def init(self) -> Any:
        return self._init(self.seed_keys())

    def like(self) -> Any:
        return jax.eval_shape(self._init, self.seed_keys())

    def chunk(self, ts) -> tuple[Any, dict]:
        return self._chunk(ts)


def export(path: str, config: PeerConfig, ts, steps: int, meta: dict | None = None) -> None:
    """The deterministic policies of every seed at `steps` into the peer policy folder `path`."""
    settings = config.settings()["agent_kwargs"]
    spec = peers.PeerSpec(algorithm=config.agent, network=AGENTS[config.agent][1],
                          hidden=tuple(settings["hidden_layer_sizes"]), activation=settings["activation"],
                          history=config.window, normalize=bool(config.settings().get("normalize_observations")),
                          lstm_size=settings.get("lstm_size", 0))
    host = distributed.to_host((ts.actor_ts.params, ts.obs_rms_state.mean, ts.obs_rms_state.var))
    stacked = {"actor": host[0], "obs_mean": np.asarray(host[1]), "obs_var": np.asarray(host[2])}
    peers.save_policies(path, spec, stacked, {"env": config.env, "world": scenarios.split_name(config.env)[1],
                                              "env_steps": steps, "seeds": config.seeds,
                                              "library": f"rejax {importlib.metadata.version('rejax')}",
                                              **(meta or {})})


def curve_rows(totals: dict, first_row: int, config: PeerConfig, before: dict | None) -> tuple[list[dict], dict]:
    """Learning-curve rows from one chunk's cumulative totals ((S, chunk_logs) each): each row's
    rates over the episodes that ended in its `log_every` steps (NaN where none did). `before`:
    the totals at the chunk's start ((S,) each; None at step 0) -> rows, the totals at its end."""
    totals = {k: np.asarray(v, np.float64) for k, v in totals.items()}
    start = {k: np.zeros(totals[k].shape[0]) if before is None else np.asarray(before[k], np.float64) for k in totals}
    prev = {k: np.concatenate([start[k][:, None], v[:, :-1]], axis=1) for k, v in totals.items()}
    d = {k: totals[k] - prev[k] for k in totals}
    rows = []
    with np.errstate(invalid="ignore", divide="ignore"):
        for s in range(config.seeds):
            for j in range(totals["episodes"].shape[1]):
                n = d["episodes"][s, j]
                rate = lambda k: d[k][s, j] / n if n > 0 else float("nan")
                rows.append({"seed": s, "env_steps": (first_row + j + 1) * config.log_every, "episodes": int(n),
                             "goal_rate": rate("goals"), "collision_rate": rate("collisions"),
                             "timeout_rate": rate("timeouts"), "return": rate("return_sum"),
                             "length": rate("length_sum")})
    return rows, {k: v[:, -1] for k, v in totals.items()}


def checked_until(config: PeerConfig, until: int | None) -> int:
    """`until` (None: the whole run) if a run of `config` can stop there, else a ValueError."""
    until = config.total_steps if until is None else until
    if not isinstance(until, int) or until % config.chunk_steps or not 0 < until <= config.total_steps:
        raise ValueError(f"until must be a multiple of {config.chunk_steps:,} steps in (0, total_steps = "
                         f"{config.total_steps:,}], got {until!r}")
    return until


def train(config: PeerConfig, out: str, log=print, until: int | None = None,
          runner: Runner | None = None) -> Any:
    """Train (or resume) the run in folder `out` -> the state at `until` environment steps per
    seed (default: `config.total_steps`); a run already past `until` is a ValueError. Writes
    config.json, curve.csv, chunks.csv, checkpoint/ and policy_<steps>/ at each budget. A run
    stopped at `until`, or anywhere, resumes to the same result as one that went on, so a long
    run can be taken in parts without changing its config. A folder holding a run of another
    config, other rejax settings or another rejax version is a ValueError."""
    until = checked_until(config, until)
    if runner is not None and runner.config != config:
        raise ValueError(f"runner is for {runner.config}, not for config {config}")
    os.makedirs(out, exist_ok=True)
    runner = runner or Runner(config)
    record = {"config": dataclasses.asdict(config), "rejax_settings": rejax_settings(runner.algo),
              "changed_from_rejax_defaults": config.settings(), "devices": len(runner.sharding.mesh.devices.flat),
              "library": f"rejax {importlib.metadata.version('rejax')}"}
    config_path = os.path.join(out, "config.json")
    if os.path.exists(config_path):
        with open(config_path) as f:
            _check_same_run(json.load(f), json.loads(json.dumps(record)), out)
    with open(config_path, "w") as f:
        json.dump(record, f, indent=2)
    if os.path.isdir(os.path.join(out, "checkpoint")) or os.path.isdir(os.path.join(out, "checkpoint.old")):
        ts = experiment.load_checkpoint(out, runner.like())
        log(f"resumed {out} at {int(np.asarray(ts.global_step)[0]):,} steps per seed")
    else:
        ts = runner.init()
    steps = int(np.asarray(ts.global_step)[0])
    if steps > until:
        raise ValueError(f"{out} is at {steps:,} steps per seed, past until ({until:,}); give a later until, or none")
    for name in ("curve.csv", "chunks.csv"):
        experiment.drop_rows_after(os.path.join(out, name), steps, key="env_steps")
    before = None if steps == 0 else {k: np.asarray(v) for k, v in jax.device_get(_totals(ts.env_state)).items()}
    wall = _last_wall(os.path.join(out, "chunks.csv"))
    while steps < until:
        t0 = time.time()
        ts, totals = runner.chunk(ts)
        totals = jax.device_get(totals)
        seconds = time.time() - t0
        rows, before = curve_rows(totals, steps // config.log_every, config, before)
        steps += config.chunk_steps
        wall += seconds
        _check_finite(ts, steps)
        # The rows and the policy before the checkpoint: a stop between them leaves rows past the
        # checkpoint, which the resumed run drops and writes again, never a chunk without rows.
        experiment.append_csv(os.path.join(out, "curve.csv"), rows)
        experiment.append_csv(os.path.join(out, "chunks.csv"), [
            {"env_steps": steps, "seconds": round(seconds, 2),
             "steps_per_second": round(config.chunk_steps * config.seeds / seconds), "wall_seconds": round(wall, 2)}])
        if steps in config.budgets:
            export(os.path.join(out, f"policy_{steps}"), config, ts, steps, {"wall_seconds": round(wall, 1)})
        experiment.save_checkpoint(out, ts)
        last = [r for r in rows if r["env_steps"] == steps]
        log(f"{config.agent} {steps:>11,} steps per seed, {wall / 60:6.1f} min: goal "
            f"{np.nanmean([r['goal_rate'] for r in last]):.3f} collision "
            f"{np.nanmean([r['collision_rate'] for r in last]):.3f} (training episodes, mean of {config.seeds} seeds); "
            f"{config.chunk_steps * config.seeds / seconds:,.0f} steps/s")
        if steps in config.budgets:
            log(f"exported {os.path.join(out, f'policy_{steps}')}")
    return ts


# What a resumed run must share with the run in its folder; `devices` may differ (the seeds are
# sharded, not split differently), and a record written before `library` was kept lacks it.
_SAME_RUN = ("config", "rejax_settings", "changed_from_rejax_defaults", "library")


def _check_same_run(stored: dict, record: dict, out: str) -> None:
    for key in _SAME_RUN:
        if key in stored and stored[key] != record[key]:
            raise ValueError(f"{out} holds a run of another {key} ({stored[key]} here, {record[key]} now); "
                             "use a new folder")


def _check_finite(ts, steps: int) -> None:
    """A diverged run stops before it checkpoints or exports NaN parameters."""
    params = jax.device_get((ts.actor_ts.params, ts.critic_ts.params))
    finite = [np.isfinite(np.asarray(x)).reshape(len(x), -1).all(1) for x in jax.tree.leaves(params)]  # (S,) each
    bad = np.flatnonzero(~np.logical_and.reduce(finite))
    if bad.size:
        raise FloatingPointError(f"non-finite actor or critic parameters after {steps:,} steps per seed, seed(s) "
                                 f"{', '.join(map(str, bad))}; nothing of this chunk was saved")


def _last_wall(path: str) -> float:
    if not os.path.exists(path):
        return 0.0
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return float(rows[-1]["wall_seconds"]) if rows else 0.0
