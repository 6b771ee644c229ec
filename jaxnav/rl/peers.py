"""Policy files of agents trained by another library (rejax's PPO, SAC, TD3), flown by jaxnav alone.

A peer policy folder holds `policy.json` (`"format": FORMAT`, the network's description, the
window it reads, the observation normalisation and how it was trained) and `params.msgpack`
(the actor's parameters and the normalisation statistics, each with a leading seed axis S). The
networks are evaluated here from their parameters by plain JAX, so the library that trained a
policy is needed to train it, not to fly it:

    spec, stacked, meta = load_policies("results/policies/v2/ppo")
    pi = policy_fn(spec, jax.tree.map(lambda x: x[0], stacked))   # a tao.WindowPolicy
    action = pi.act(window, key)                                   # window (spec.history, obs_dim)

Every policy is flown deterministically, as jaxnav's own agents are: the Gaussian's mean (PPO,
clipped to the action box), the squashed Gaussian's tanh of the mean (SAC), the actor's output
(TD3). Networks (rejax 0.1.3's module layouts):

- `gaussian_mlp`: {"params": {"features": {"Dense_i"}, "action_mean", "action_log_std"}};
- `squashed_gaussian_mlp`: {"params": {"features": {"Dense_i"}, "action_mean", "action_log_std"}};
- `deterministic_mlp`: {"params": {"Dense_0", ..., "Dense_n"}}, the last one the output;
- `tao_gaussian`: {"params": {"backbone", "action_mean", "action_log_std"}}: TAO-TD3's encoder
  (`jaxnav.rl.networks.Backbone`, feature MLP `hidden` then an LSTM of `lstm_size`) on the window,
  then the Gaussian's mean (`jaxnav.rl.peer_training.TaoGaussianPolicy`).

Hidden layers are Dense then the activation. An MLP flattens its input first, so one trained on
`jaxnav.env.wrappers.ObservationWindow` reads its (H, obs_dim) window as one vector; `tao_gaussian`
reads the window row by row, as TAO-TD3 does (its feature MLP on each row, its LSTM over them).
"""
from __future__ import annotations

import dataclasses
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization

from jaxnav.rl import networks, tao

FORMAT = "jaxnav-peer-policy/1"
# The peer agents `jaxnav.rl.peer_training` trains (rejax's), by their names in reports; none is
# among eval.py's defaults.
ALGORITHMS = ("ppo", "ppo_window", "ppo_tao", "rejax_sac", "rejax_td3")
NETWORKS = ("gaussian_mlp", "squashed_gaussian_mlp", "deterministic_mlp", "tao_gaussian")
ACTIVATIONS = {"swish": jax.nn.swish, "relu": jax.nn.relu, "tanh": jnp.tanh, "gelu": jax.nn.gelu,
               "leaky_relu": jax.nn.leaky_relu}
HISTORY = 20  # the window of the peers that read one (`ppo_window`, `ppo_tao`) unless set: the paper's H
TAO_ACTIVATION = "leaky_relu"  # fixed inside `networks.Backbone` (slope 0.01)
NORM_EPS = 1e-8  # rejax's `normalize_obs`: (x - mean) / sqrt(var + 1e-8)


@dataclasses.dataclass(frozen=True)
class PeerSpec:
    """What rebuilds a peer's deterministic policy: hashable, so a static `jit` argument.

    algorithm: its name in reports (e.g. `ppo`); network: one of `NETWORKS`; hidden: the hidden
    layer sizes; activation: a key of `ACTIVATIONS`; history: the observations its network reads,
    H (1: the present one; H > 1: trained on `ObservationWindow(env, H)`); normalize: whether its
    input is normalised by the stored running mean and variance."""

    algorithm: str
    network: str
    hidden: tuple[int, ...]
    activation: str
    history: int
    normalize: bool
    lstm_size: int = 0  # the LSTM of a `tao_gaussian` network; 0 for the MLPs

    def __post_init__(self):
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {self.algorithm!r}")
        if self.network not in NETWORKS:
            raise ValueError(f"network must be one of {', '.join(NETWORKS)}, got {self.network!r}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {', '.join(ACTIVATIONS)}, got {self.activation!r}")
        if not isinstance(self.history, int) or self.history < 1:
            raise ValueError(f"history must be an integer >= 1, got {self.history!r}")
        if not self.hidden or not all(isinstance(h, int) and h >= 1 for h in self.hidden):
            raise ValueError(f"hidden must be one or more layer sizes, integers >= 1, got {self.hidden!r}")
        if (self.network == "tao_gaussian") != (self.lstm_size > 0):
            raise ValueError(f"lstm_size must be > 0 exactly for a tao_gaussian network, got {self.lstm_size!r} "
                             f"for {self.network}")
        if self.network == "tao_gaussian" and self.activation != TAO_ACTIVATION:
            raise ValueError(f"a tao_gaussian network's activation is TAO-TD3's, {TAO_ACTIVATION} "
                             f"(`networks.Backbone`), got {self.activation!r}")


def _dense(layer: dict, x: jax.Array) -> jax.Array:
    return x @ layer["kernel"] + layer["bias"]


def _mlp(layers: dict, count: int, x: jax.Array, activation) -> jax.Array:
    for i in range(count):
        x = activation(_dense(layers[f"Dense_{i}"], x))
    return x


def deterministic_action(spec: PeerSpec, params: dict, obs: jax.Array) -> jax.Array:
    """One seed's deterministic action for one observation, (H, obs_dim) or (obs_dim,) -> (2,)
    in [-1, 1]. `params`: {"actor": ..., "obs_mean", "obs_var"} of one seed."""
    x = jnp.asarray(obs, jnp.float32)
    if spec.normalize:
        x = (x - params["obs_mean"]) / jnp.sqrt(params["obs_var"] + NORM_EPS)
    net = params["actor"]["params"]
    if spec.network == "tao_gaussian":
        backbone = networks.Backbone(recurrent=True, feature_sizes=spec.hidden, lstm_size=spec.lstm_size)
        h = backbone.apply({"params": net["backbone"]}, x.reshape(1, spec.history, -1))[0]
        return jnp.clip(_dense(net["action_mean"], h), -1.0, 1.0)
    x = x.reshape(-1)
    act = ACTIVATIONS[spec.activation]
    if spec.network == "deterministic_mlp":
        n = len(spec.hidden)
        return jnp.tanh(_dense(net[f"Dense_{n}"], _mlp(net, n, x, act)))
    mean = _dense(net["action_mean"], _mlp(net["features"], len(spec.hidden), x, act))
    return jnp.clip(mean, -1.0, 1.0) if spec.network == "gaussian_mlp" else jnp.tanh(mean)


def policy_fn(spec: PeerSpec, params: dict) -> tao.WindowPolicy:
    """The deterministic policy of one seed's params as episode loops run it: rows are the
    observations, and it reads the last `spec.history` of them (a window of H = 1 is the present
    observation alone)."""
    def act(window, key):
        return deterministic_action(spec, params, window if spec.history > 1 else window[-1])

    return tao.WindowPolicy(row=lambda obs: obs, act=act)


def is_peer_folder(path: str) -> bool:
    """Whether `path` holds a peer policy (policy.json with `"format": FORMAT`)."""
    meta = os.path.join(path, "policy.json")
    if not os.path.exists(meta):
        return False
    with open(meta) as f:
        return json.load(f).get("format") == FORMAT


def save_policies(path: str, spec: PeerSpec, stacked: dict, meta: dict | None = None) -> None:
    """Write stacked (S, ...) peer params ({"actor", "obs_mean", "obs_var"}) and their spec."""
    os.makedirs(path, exist_ok=True)
    with open(os.path.join(path, "params.msgpack"), "wb") as f:
        f.write(serialization.msgpack_serialize(jax.device_get(stacked)))
    spec_json = dataclasses.asdict(spec) | {"hidden": list(spec.hidden)}
    with open(os.path.join(path, "policy.json"), "w") as f:
        json.dump({"format": FORMAT, **spec_json, **(meta or {})}, f, indent=2)


def load_policies(path: str) -> tuple[PeerSpec, dict, dict]:
    """-> (spec, stacked params with a leading seed axis, the policy.json contents)."""
    if not is_peer_folder(path) or not os.path.exists(os.path.join(path, "params.msgpack")):
        raise FileNotFoundError(f"{path} is not a peer policy folder (needs policy.json of format {FORMAT} "
                                "and params.msgpack)")
    with open(os.path.join(path, "policy.json")) as f:
        meta = json.load(f)
    spec = PeerSpec(**{k.name: tuple(meta[k.name]) if k.name == "hidden" else meta[k.name]
                       for k in dataclasses.fields(PeerSpec) if k.name in meta})
    with open(os.path.join(path, "params.msgpack"), "rb") as f:
        params = serialization.msgpack_restore(f.read())
    if set(params) != {"actor", "obs_mean", "obs_var"}:
        raise ValueError(f"{path}: params.msgpack must hold actor, obs_mean and obs_var, has {sorted(params)}")
    seeds = {np.shape(x)[0] for x in jax.tree.leaves(params)}
    if len(seeds) != 1:
        raise ValueError(f"{path}: the parameters disagree on the number of seeds ({sorted(seeds)})")
    check_params(spec, params, path)
    return spec, jax.tree.map(jnp.asarray, params), meta


def _kernel_sizes(layers: dict, count: int) -> list[tuple[int, ...]]:
    return [tuple(np.shape(layers[f"Dense_{i}"]["kernel"])[1:]) for i in range(count)]


def check_params(spec: PeerSpec, stacked: dict, path: str = "params") -> None:
    """A ValueError unless the stacked (S, ...) params are the network `spec` names: its layers
    and their widths, an output of 2, normalisation statistics of the window's shape ((H,
    obs_dim), or (obs_dim,) for H = 1), and a first layer that reads that window (flattened for
    an MLP, row by row for `tao_gaussian`)."""
    try:
        net = stacked["actor"]["params"]
        obs_dim = np.shape(stacked["obs_mean"])[-1]
        window = (spec.history, obs_dim) if spec.history > 1 else (obs_dim,)
        n = len(spec.hidden)
        if spec.network == "tao_gaussian":
            layers, head = net["backbone"]["feature_mlp"], net["action_mean"]
            sizes, width = [obs_dim, *spec.hidden], spec.lstm_size
            lstm = {"lstm": (tuple(np.shape(net["backbone"]["lstm"]["ii"]["kernel"])[1:]),
                             tuple(np.shape(net["backbone"]["lstm"]["hi"]["kernel"])[1:]))}
            want_lstm = {"lstm": ((spec.hidden[-1], width), (width, width))}
        else:
            layers = net if spec.network == "deterministic_mlp" else net["features"]
            head = net[f"Dense_{n}"] if spec.network == "deterministic_mlp" else net["action_mean"]
            sizes, width, lstm, want_lstm = [spec.history * obs_dim, *spec.hidden], spec.hidden[-1], {}, {}
        got = {"layers": sum(k.startswith("Dense_") for k in layers), "hidden": _kernel_sizes(layers, n),
               "output": tuple(np.shape(head["kernel"])[1:]), **lstm,
               "obs_mean": np.shape(stacked["obs_mean"])[1:], "obs_var": np.shape(stacked["obs_var"])[1:]}
        want = {"layers": n + (spec.network == "deterministic_mlp"), "hidden": list(zip(sizes, sizes[1:])),
                "output": (width, 2), **want_lstm, "obs_mean": window, "obs_var": window}
    except (KeyError, IndexError, TypeError) as err:
        raise ValueError(f"{path}: the parameters are not a {spec.network} network ({type(err).__name__}: "
                         f"{err})") from None
    if got != want:
        raise ValueError(f"{path}: the parameters do not match the {spec.network} network of policy.json: "
                         f"{got} against {want}")
