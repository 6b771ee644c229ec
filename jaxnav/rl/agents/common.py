"""Hyperparameters, agent state, network assembly and backbone sharing for TD3/TAO-TD3/SAC.

Parameter layout (``AgentState.params``)::

    {"critic": {"backbone": ..., "q": TwinQ params},
     "actor":  {"head": actor params, ["backbone": ... only with backbone="separate"]},
     ["log_alpha": () float32, SAC only]}

``target_params`` has the same ``critic``/``actor`` entries (SAC: ``critic`` only).

Backbone sharing (``HParams.backbone``):

* ``"shared"`` (default): one backbone, owned by the critic and trained by the critic loss
  only; the actor head sees ``stop_gradient(h)`` of the critic's backbone (its target copy
  for the target actor). The actor optimiser holds the actor head only.
* ``"separate"``: the actor owns its own backbone (and target copy), trained by the actor loss.

The same setting applies to the feed-forward baselines, whose "backbone" is the 128-64
feature MLP, so the LSTM window is the only difference between TD3 and TAO-TD3; the stacked
TD3's feature MLP reads the flattened window (first layer ``H * obs_dim`` wide): TAO-TD3's
window and replay, without the LSTM.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Optional, Tuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from jaxnav.rl import networks

PAPER_ALGORITHMS = ("tao_td3", "td3", "sac")  # `train.py --algo all`, eval.py's default
# td3_stacked (ours, opt-in): TD3 whose feature MLP reads the whole TAO window flattened,
# memory without recurrence, the baseline that tells the LSTM's share from the window's.
ALGORITHMS = PAPER_ALGORITHMS + ("td3_stacked",)
BACKBONES = ("shared", "separate")


def _static(default, doc: str):
    """A static field: sizes and structure; ``doc`` (with the value's source: paper, spec or
    ours) feeds ``--help``."""
    return dataclasses.field(default=default, metadata={"doc": doc, "tunable": False})


def _tunable(default, doc: str):
    """A continuous setting that is a pytree leaf, so that it can be traced and vmapped beside
    the seed axis (sweeps); closed over as a Python number it is a compile-time constant."""
    return dataclasses.field(default=default, metadata={"doc": doc, "tunable": True})


@dataclasses.dataclass(frozen=True)
class HParams:
    """Every Table III value (paper default) plus the settings the paper leaves open (ours).

    A pytree: the continuous settings (``TUNABLE``: learning rates, weight decay, gamma, tau,
    noise, SAC's temperature) are its leaves, everything else is static structure. Closed over
    or passed as a static argument it is a set of constants, as before; passed through
    ``jit``/``vmap`` its leaves are traced, so ``stack_hparams`` of several settings trains them
    in one program. Invalid values raise ``ValueError`` (traced values are checked where they
    are made, e.g. by ``stack_hparams``).
    """

    algorithm: str = _static("tao_td3", "'tao_td3' | 'td3' | 'sac' (the paper's), or 'td3_stacked': TD3 on the "
                             "flattened H-observation window (ours)")
    backbone: str = _static("shared", "'shared': one backbone trained by the critic, the actor reads it through "
                                      "stop_gradient; 'separate': one each (ours, SPEC §6)")
    # --- sizes
    obs_dim: int = _static(23, "3 + B observation entries")
    action_dim: int = _static(2, "(v, omega) in [-1, 1]^2")
    history: int = _static(20, "TAO window length H (paper: 20)")
    feature_sizes: Tuple[int, ...] = _static((128, 64), "per-row feature MLP (paper)")
    lstm_size: int = _static(64, "LSTM hidden size (ours)")
    head_sizes: Tuple[int, ...] = _static((400, 300), "actor and critic head MLPs (paper)")
    negative_slope: float = _static(0.01, "LeakyReLU slope (ours: flax default)")
    precision: str = _static("float32", "matmul inputs: 'float32', or 'bfloat16' with float32 accumulation, params, "
                             "losses, replay and env (ours, issue 12; see kernels.bf16_matmul)")
    # --- Table III, common
    actor_lr: float = _tunable(1e-4, "actor learning rate (paper)")
    critic_lr: float = _tunable(1e-4, "critic learning rate (paper)")
    weight_decay: float = _tunable(0.01, "AdamW decoupled weight decay (ours)")
    batch_size: int = _static(64, "mini-batch size (paper)")
    replay_capacity: int = _static(50_000, "replay capacity in transitions (paper)")
    replay_extra_slots: Optional[int] = _static(None, "None: replay.default_extra_slots (ours)")
    critic_updates: int = _static(10, "critic updates per episode (paper)")
    actor_updates: int = _static(5, "actor updates per episode (paper); delay = 10 / 5 = 2")
    gamma: float = _tunable(0.99, "discount (paper)")
    tau: float = _tunable(0.005, "soft-update coefficient, after each actor update (paper)")
    max_episode_steps: int = _static(300, "max episode duration (paper)")
    # --- Table III, TD3 / TAO-TD3
    exploration_std: float = _tunable(0.15, "policy (exploration) noise std (paper)")
    exploration_clip: float = _tunable(0.5, "exploration noise clip (ours)")
    target_noise_std: float = _tunable(0.2, "target policy smoothing std (ours: TD3 default)")
    target_noise_clip: float = _tunable(0.5, "target policy smoothing clip (ours: TD3 default)")
    # --- Table III, SAC
    alpha_lr: float = _tunable(1e-4, "temperature learning rate (paper), plain Adam (ours)")
    target_entropy: Optional[float] = _tunable(None, "None: -action_dim = -2 (spec)")
    init_log_alpha: float = _tunable(0.0, "initial temperature alpha = 1 (ours)")
    log_std_min: float = _static(math.log(1e-3), "log-std clip, lower (paper: 1e-3)")
    log_std_max: float = _static(2.0, "log-std clip, upper (ours)")

    def __post_init__(self):
        _validate(self)

    def replace(self, **changes) -> "HParams":
        """A copy with ``changes``, validated."""
        return dataclasses.replace(self, **changes)

    # --- derived
    @property
    def recurrent(self) -> bool:
        """True for TAO-TD3 (LSTM on the window)."""
        return self.algorithm == "tao_td3"

    @property
    def stacked(self) -> bool:
        """True for the stacked-window TD3 (feature MLP on the flattened window)."""
        return self.algorithm == "td3_stacked"

    @property
    def is_sac(self) -> bool:
        return self.algorithm == "sac"

    @property
    def replay_history(self) -> int:
        """Window length to sample from the replay: ``history`` for the agents that read the
        window (TAO-TD3, the stacked TD3), 1 for those that read the present observation."""
        return self.history if self.recurrent or self.stacked else 1

    @property
    def policy_delay(self) -> int:
        """Critic updates per actor update (paper: 10 / 5 = 2)."""
        return self.critic_updates // self.actor_updates

    @property
    def target_entropy_value(self) -> float | jax.Array:
        return -float(self.action_dim) if self.target_entropy is None else self.target_entropy


TUNABLE = tuple(f.name for f in dataclasses.fields(HParams) if f.metadata["tunable"])
_STATIC = tuple(f.name for f in dataclasses.fields(HParams) if not f.metadata["tunable"])
# The tunable settings each algorithm reads (a sweep over another one would train copies).
TUNABLE_BY_ALGORITHM = {
    "td3": ("actor_lr", "critic_lr", "weight_decay", "gamma", "tau", "exploration_std",
            "exploration_clip", "target_noise_std", "target_noise_clip"),
    "sac": ("actor_lr", "critic_lr", "weight_decay", "gamma", "tau", "alpha_lr", "target_entropy",
            "init_log_alpha"),
}
TUNABLE_BY_ALGORITHM["tao_td3"] = TUNABLE_BY_ALGORITHM["td3_stacked"] = TUNABLE_BY_ALGORITHM["td3"]


def _unflatten(static, leaves) -> HParams:
    # Bypasses __init__: jax rebuilds pytrees with tracers, axis specs or placeholders as leaves,
    # which are not settings to validate.
    hp = object.__new__(HParams)
    for name, value in zip(_STATIC, static):
        object.__setattr__(hp, name, value)
    for name, value in zip(TUNABLE, leaves):
        object.__setattr__(hp, name, value)
    return hp


def _flatten(hp: HParams):
    return [getattr(hp, n) for n in TUNABLE], tuple(getattr(hp, n) for n in _STATIC)


_KEYS = tuple(jax.tree_util.GetAttrKey(n) for n in TUNABLE)
jax.tree_util.register_pytree_with_keys(
    HParams,
    lambda hp: (list(zip(_KEYS, _flatten(hp)[0])), _flatten(hp)[1]),
    _unflatten,
    flatten_func=_flatten,
)


def stack_hparams(settings: list[HParams]) -> HParams:
    """One ``HParams`` whose tunable leaves are float32 arrays ``(len(settings),)``, for
    ``vmap`` over settings (rows); the settings must share every static field."""
    if not settings:
        raise ValueError("stack_hparams needs at least one setting")
    first = jax.tree.structure(settings[0])
    for hp in settings[1:]:
        if jax.tree.structure(hp) != first:
            differ = [n for n in _STATIC if getattr(hp, n) != getattr(settings[0], n)]
            differ += [n for n in TUNABLE if (getattr(hp, n) is None) != (getattr(settings[0], n) is None)]
            raise ValueError(f"stack_hparams: settings differ in static fields ({', '.join(differ)}); "
                             f"only {', '.join(TUNABLE)} may vary")
    return jax.tree.map(lambda *v: jnp.asarray(np.asarray(v, np.float32)), *settings)


def _validate(hp: HParams) -> None:
    def choice(name, allowed):
        val = getattr(hp, name)
        if val not in allowed:
            raise ValueError(f"{name}={val!r} is unknown; allowed: {', '.join(allowed)}")

    def positive_int(name):
        val = getattr(hp, name)
        if isinstance(val, bool) or not isinstance(val, int) or val < 1:
            raise ValueError(f"{name} must be an int >= 1, got {val!r}")

    def in_range(name, lo, hi, lo_open=False, hi_open=False):
        val = getattr(hp, name)
        if isinstance(val, jax.core.Tracer):
            return  # checked where it was made
        if isinstance(val, (np.ndarray, jax.Array)) and np.issubdtype(val.dtype, np.floating):
            values = [float(v) for v in np.asarray(val).ravel()]  # stacked settings: each one
        else:
            values = [val]
        for v in values:
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            ok = ok and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
            if not ok:
                lb, rb = "(" if lo_open else "[", ")" if hi_open else "]"
                raise ValueError(f"{name} must be in {lb}{lo}, {hi}{rb}, got {v!r}")

    choice("algorithm", ALGORITHMS)
    choice("backbone", BACKBONES)
    choice("precision", networks.PRECISIONS)
    for name in (
        "obs_dim", "action_dim", "history", "lstm_size", "batch_size", "replay_capacity",
        "critic_updates", "actor_updates", "max_episode_steps",
    ):
        positive_int(name)
    for name in ("feature_sizes", "head_sizes"):
        val = getattr(hp, name)
        if not isinstance(val, tuple) or not val or any(
            isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in val
        ):
            raise ValueError(f"{name} must be a non-empty tuple of ints >= 1, got {val!r}")
    if hp.replay_extra_slots is not None and (
        not isinstance(hp.replay_extra_slots, int) or hp.replay_extra_slots < 1
    ):
        raise ValueError(f"replay_extra_slots must be None or an int >= 1, got {hp.replay_extra_slots!r}")
    if hp.batch_size > hp.replay_capacity:
        raise ValueError(
            f"batch_size={hp.batch_size} must be <= replay_capacity={hp.replay_capacity}"
        )
    if hp.critic_updates % hp.actor_updates:
        raise ValueError(
            f"critic_updates={hp.critic_updates} must be a multiple of "
            f"actor_updates={hp.actor_updates} (actor every critic_updates/actor_updates steps)"
        )
    in_range("gamma", 0.0, 1.0, lo_open=True)
    in_range("tau", 0.0, 1.0, lo_open=True)
    for name in ("actor_lr", "critic_lr", "alpha_lr"):
        in_range(name, 0.0, math.inf, lo_open=True, hi_open=True)
    in_range("weight_decay", 0.0, math.inf, hi_open=True)
    in_range("negative_slope", 0.0, 1.0)
    for name in ("exploration_std", "exploration_clip", "target_noise_std", "target_noise_clip"):
        in_range(name, 0.0, math.inf, hi_open=True)
    in_range("init_log_alpha", -math.inf, math.inf, lo_open=True, hi_open=True)
    if hp.target_entropy is not None:
        in_range("target_entropy", -math.inf, math.inf, lo_open=True, hi_open=True)
    in_range("log_std_min", -math.inf, math.inf, lo_open=True, hi_open=True)
    in_range("log_std_max", hp.log_std_min, math.inf, lo_open=True, hi_open=True)


@struct.dataclass
class AgentState:
    """Everything an agent updates. A pytree: ``jax.vmap(init)(keys)`` stacks seeds."""

    params: Any  # see module doc
    target_params: Any  # {"critic": ..., "actor": ...} (SAC: critic only)
    actor_opt_state: Any
    critic_opt_state: Any
    alpha_opt_state: Any  # SAC: Adam state of log_alpha; TD3: empty tuple
    critic_steps: jax.Array  # () int32, critic updates done
    actor_steps: jax.Array  # () int32, actor updates done


# ------------------------------------------------------------------ modules


# `precision` overrides hp.precision: parameters are made by the float32 modules in either
# precision (the same tree, the same initial values; only the arithmetic differs).
def backbone_module(hp: HParams, precision: str | None = None) -> networks.Backbone:
    return networks.Backbone(hp.recurrent, hp.feature_sizes, hp.lstm_size, hp.negative_slope, precision or hp.precision,
                             stacked=hp.stacked)


def actor_module(hp: HParams, precision: str | None = None) -> networks.GaussianActor | networks.DeterministicActor:
    if hp.is_sac:
        return networks.GaussianActor(hp.head_sizes, hp.action_dim, hp.negative_slope, hp.log_std_min,
                                      hp.log_std_max, precision or hp.precision)
    return networks.DeterministicActor(hp.head_sizes, hp.action_dim, hp.negative_slope, precision or hp.precision)


def critic_module(hp: HParams, precision: str | None = None) -> networks.TwinQ:
    return networks.TwinQ(hp.head_sizes, hp.negative_slope, precision or hp.precision)


def feature_dim(hp: HParams) -> int:
    """Size of the backbone feature ``h``."""
    return hp.lstm_size if hp.recurrent else hp.feature_sizes[-1]


def dummy_window(hp: HParams) -> jax.Array:
    return jnp.zeros((1, hp.replay_history, hp.obs_dim), jnp.float32)


def init_params(key: jax.Array, hp: HParams) -> dict:
    k_bb, k_abb, k_actor, k_q = jax.random.split(key, 4)
    bb = backbone_module(hp, "float32")
    window = dummy_window(hp)
    critic_bb = bb.init(k_bb, window)
    h = jnp.zeros((1, feature_dim(hp)), jnp.float32)
    params = {
        "critic": {
            "backbone": critic_bb,
            "q": critic_module(hp, "float32").init(k_q, h, jnp.zeros((1, hp.action_dim))),
        },
        "actor": {"head": actor_module(hp, "float32").init(k_actor, h)},
    }
    if hp.backbone == "separate":
        params["actor"]["backbone"] = bb.init(k_abb, window)
    if hp.is_sac:
        params["log_alpha"] = jnp.asarray(hp.init_log_alpha, jnp.float32)
    return params


# ------------------------------------------------------------------ forward passes


def critic_features(critic_params: dict, window: jax.Array, hp: HParams) -> jax.Array:
    """Critic feature ``h`` ``(B, F)`` of windows ``(B, H, obs_dim)``."""
    return backbone_module(hp).apply(critic_params["backbone"], window)


def actor_features(
    actor_params: dict, critic_params: dict, window: jax.Array, hp: HParams, critic_h=None
) -> jax.Array:
    """Actor feature ``(B, F)``: ``stop_gradient`` of the critic's ``h`` when shared (reuses
    ``critic_h`` if given), the actor's own backbone when separate."""
    if hp.backbone == "shared":
        if critic_h is None:
            critic_h = critic_features(critic_params, window, hp)
        return jax.lax.stop_gradient(critic_h)
    return backbone_module(hp).apply(actor_params["backbone"], window)


def actor_head(actor_params: dict, h: jax.Array, hp: HParams) -> jax.Array | tuple[jax.Array, jax.Array]:
    """TD3: action ``(B, A)``; SAC: ``(mean, log_std)``, each ``(B, A)``."""
    return actor_module(hp).apply(actor_params["head"], h)


def q_values(critic_params: dict, h: jax.Array, action: jax.Array, hp: HParams) -> tuple[jax.Array, jax.Array]:
    """Twin Q ``((B,), (B,))`` from critic feature ``h`` and action ``(B, A)``."""
    return critic_module(hp).apply(critic_params["q"], h, action)


def policy(params: dict, window: jax.Array, hp: HParams) -> jax.Array | tuple[jax.Array, jax.Array]:
    """Online actor on windows ``(B, H, obs_dim)``: TD3 action or SAC ``(mean, log_std)``."""
    h = actor_features(params["actor"], params["critic"], window, hp)
    return actor_head(params["actor"], h, hp)


def _actor_backbone(params: dict, hp: HParams) -> dict:
    return params["critic"]["backbone"] if hp.backbone == "shared" else params["actor"]["backbone"]


def window_row(params: dict, obs: jax.Array, hp: HParams) -> jax.Array:
    """One observation ``(obs_dim,)`` -> its row of the acting window (``networks.backbone_row``
    of the backbone the actor reads)."""
    return networks.backbone_row(backbone_module(hp), _actor_backbone(params, hp), obs)


def policy_on_rows(params: dict, rows: jax.Array, hp: HParams) -> jax.Array | tuple[jax.Array, jax.Array]:
    """``policy`` on windows of rows ``(B, H, row_dim)`` (``window_row`` of each observation)."""
    h = networks.backbone_from_rows(backbone_module(hp), _actor_backbone(params, hp), rows)
    return actor_head(params["actor"], h, hp)


# ------------------------------------------------------------------ optimisers


def actor_tx(hp: HParams) -> optax.GradientTransformation:
    return optax.adamw(hp.actor_lr, weight_decay=hp.weight_decay)


def critic_tx(hp: HParams) -> optax.GradientTransformation:
    return optax.adamw(hp.critic_lr, weight_decay=hp.weight_decay)


def alpha_tx(hp: HParams) -> optax.GradientTransformation:
    # Plain Adam: weight decay would pull log_alpha to 0 (alpha = 1), biasing the temperature.
    return optax.adam(hp.alpha_lr)


def apply_grads(tx, grads, opt_state, params) -> tuple[Any, Any]:
    updates, opt_state = tx.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state


def soft_update(target, online, tau: float) -> Any:
    """``target <- tau * online + (1 - tau) * target`` leafwise."""
    return jax.tree_util.tree_map(lambda t, o: tau * o + (1.0 - tau) * t, target, online)


def critic_regression_step(state, batch: dict, y: jax.Array, hp: HParams) -> tuple[AgentState, dict]:
    """One gradient step of both critics towards the fixed target ``y`` (B,) (eq. 8's loss,
    summed over the twins); shared by TD3/TAO-TD3 and SAC, which differ only in ``y``."""

    def loss_fn(critic_params):
        h = critic_features(critic_params, batch["obs"], hp)
        q1, q2 = q_values(critic_params, h, batch["action"], hp)
        return jnp.mean((q1 - y) ** 2) + jnp.mean((q2 - y) ** 2), q1

    (loss, q1), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params["critic"])
    critic, opt = apply_grads(critic_tx(hp), grads, state.critic_opt_state, state.params["critic"])
    state = state.replace(
        params={**state.params, "critic": critic},
        critic_opt_state=opt,
        critic_steps=state.critic_steps + 1,
    )
    return state, {"critic_loss": loss, "q_mean": jnp.mean(q1), "target_mean": jnp.mean(y)}


def init_state(key: jax.Array, hp: HParams) -> AgentState:
    params = init_params(key, hp)
    target = {"critic": params["critic"]}
    if not hp.is_sac:
        target["actor"] = params["actor"]
    return AgentState(
        params=params,
        target_params=jax.tree_util.tree_map(jnp.array, target),
        actor_opt_state=actor_tx(hp).init(params["actor"]),
        critic_opt_state=critic_tx(hp).init(params["critic"]),
        alpha_opt_state=alpha_tx(hp).init(params["log_alpha"]) if hp.is_sac else (),
        critic_steps=jnp.zeros((), jnp.int32),
        actor_steps=jnp.zeros((), jnp.int32),
    )
