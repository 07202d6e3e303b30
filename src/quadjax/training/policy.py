"""Trained policies as plain functions ``obs -> action``, from either trainer's checkpoint.

    from quadjax.training import load_policy

    policy = load_policy("runs/hover")      # a run folder (newest checkpoint) or a checkpoint
    action = policy(obs)                    # (..., obs_size) -> (..., action_size), in [-1, 1]
    env = policy.make_env()                 # the QuadEnv the policy was trained on

The call is a pure JAX function (jit, vmap and ``lax.scan`` it), deterministic: the
mean action of the Gaussian policy. Brax checkpoints rebuild Brax's own PPO networks;
stable-baselines3 checkpoints are exported at save time to the weights of the SB3
``MlpPolicy`` actor (no torch needed to fly them).
"""

from __future__ import annotations

import dataclasses
import functools
import os
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from quadjax.optional import require
from quadjax.training.checkpoint import (
    CheckpointError,
    read_file,
    read_meta,
    resolve_checkpoint,
)

__all__ = ["Policy", "load_policy", "brax_networks", "brax_to_bytes", "brax_from_bytes"]

_ACT = {"tanh": jnp.tanh, "relu": jax.nn.relu, "silu": jax.nn.silu, "elu": jax.nn.elu}


@dataclasses.dataclass(frozen=True)
class Policy:
    """A deterministic trained policy. Call it on observations to get actions."""

    fn: Any
    """The pure function ``obs -> action``."""
    meta: dict
    """Checkpoint metadata: trainer, task, step, sizes, network and training config."""
    apply: Any = None
    """``apply(weights, obs) -> action``: the same function with the weights an argument,
    so that one compiled program flies every checkpoint of a network (selection)."""
    weights: Any = None
    """The weights ``apply`` takes (a pytree of arrays)."""

    def __call__(self, obs):
        """Actions in [-1, 1] for observations (any leading batch shape)."""
        return self.fn(obs)

    @property
    def trainer(self) -> str:
        """The trainer that wrote the checkpoint: "brax", "sb3" or "apg"."""
        return self.meta["trainer"]

    @property
    def task(self) -> str:
        """The task the policy flies: "hover" or "track"."""
        return self.meta["task"]

    @property
    def step(self) -> int:
        """Environment steps trained when the checkpoint was written."""
        return self.meta["step"]

    def make_env(self, **overrides):
        """The :class:`~quadjax.envs.QuadEnv` the policy was trained on.

        Its vehicle is the one the checkpoint recorded (``meta["physics"]``), not the
        preset of that name today: a ``UserWarning`` says when the two differ. Keyword
        arguments override entries of the config's ``env`` section, e.g.
        ``randomization=None`` or ``params="quad450_x"``.
        """
        from quadjax.training.config import make_env

        if "params" not in overrides:
            vehicle = self.recorded_vehicle()
            if vehicle is not None:
                overrides["params"] = vehicle
        return make_env(self.meta["config"], **overrides)

    def recorded_vehicle(self):
        """The vehicle the run trained on, as recorded (None for older checkpoints).

        Warns when the preset it was named by now holds other values.
        """
        import warnings

        from quadjax.params import load_params, params_from_dict, params_to_dict

        physics = self.meta.get("physics")
        if physics is None:
            return None
        vehicle = params_from_dict(physics["vehicle"], "the checkpoint's recorded vehicle")
        try:
            now = params_to_dict(load_params(physics["preset"]))
        except ValueError:
            now = None  # a preset that is gone: the record is all there is
        if now is not None and now != physics["vehicle"]:
            warnings.warn(
                f"preset {physics['preset']!r} now differs from the vehicle this run "
                f"trained on; flying the recorded one (physics sha256 "
                f"{physics['sha256'][:12]}). Pass params=... to fly another.",
                UserWarning,
                stacklevel=3,
            )
        return vehicle


def brax_networks(obs_size, action_size: int, network: dict):
    """Brax PPO networks (observation normalisation on) for a config's ``network`` section.

    ``obs_size`` is the observation length, or with ``network.value_obs: privileged`` the
    shapes ``{"state": (n,), "privileged_state": (m,)}``: the value network then reads the
    privileged entry, the policy the state (an asymmetric actor-critic).
    """
    require("brax", "a Brax-layout policy")
    from brax.training.acme import running_statistics
    from brax.training.agents.ppo import networks as ppo_networks

    keys = {"value_obs_key": "privileged_state"} if _privileged(network) else {}
    return ppo_networks.make_ppo_networks(
        obs_size,
        action_size,
        preprocess_observations_fn=running_statistics.normalize,
        policy_hidden_layer_sizes=tuple(network["policy_hidden"]),
        value_hidden_layer_sizes=tuple(network["value_hidden"]),
        activation=_ACT[network["activation"]],
        init_noise_std=float(network["init_noise_std"]),
        **keys,
    )


def _privileged(network: dict) -> bool:
    # Checkpoints written before the option have no key: the plain critic.
    return network.get("value_obs", "observation") == "privileged"


def _brax_obs_size(meta: dict):
    """The observation length a Brax checkpoint's networks read, or their shapes per key."""
    n = meta["obs_size"]
    if not _privileged(meta["network"]):
        return n
    return {"state": (n,), "privileged_state": (meta["value_obs_size"],)}


def _brax_template(meta: dict):
    require("brax", "a Brax-layout policy")
    from brax.training.acme import running_statistics, specs

    size = _brax_obs_size(meta)
    nets = brax_networks(size, meta["action_size"], meta["network"])
    key_p, key_v = jax.random.split(jax.random.PRNGKey(0))
    # Only the shapes matter (the weights are read from the file): no op-by-op init.
    if isinstance(size, dict):
        spec = {k: specs.Array(shape, jnp.float32) for k, shape in size.items()}
    else:
        spec = specs.Array((size,), jnp.float32)
    shapes = jax.eval_shape(
        lambda: (
            running_statistics.init_state(spec),
            nets.policy_network.init(key_p),
            nets.value_network.init(key_v),
        )
    )
    return nets, jax.tree_util.tree_map(lambda a: np.zeros(a.shape, a.dtype), shapes)


def check_finite_params(params, what: str = "policy parameters"):
    """Refuse a parameter tree with a non-finite value: a checkpoint is never NaN.

    Raises:
        CheckpointError: how many values are non-finite (training diverged).
    """
    leaves = [np.asarray(x) for x in jax.tree_util.tree_leaves(jax.device_get(params))]
    leaves = [x for x in leaves if np.issubdtype(x.dtype, np.floating)]
    bad = sum(int(np.sum(~np.isfinite(x))) for x in leaves)
    if bad:
        total = sum(x.size for x in leaves)
        raise CheckpointError(
            f"{what}: {bad} of {total} values are not finite (training diverged); "
            "not written as a checkpoint"
        )
    return params


def brax_to_bytes(params) -> bytes:
    """Serialise Brax PPO params ``(normalizer, policy, value)``; refuses non-finite ones."""
    require("flax", "a Brax-layout policy")
    from flax import serialization

    return serialization.to_bytes(check_finite_params(jax.device_get(params)))


def brax_from_bytes(meta: dict, data: bytes, where: str = "checkpoint"):
    """Brax PPO params from :func:`brax_to_bytes` output, checked against ``meta``."""
    require("flax", "a Brax-layout policy")
    from flax import serialization

    _, template = _brax_template(meta)
    try:
        params = serialization.from_bytes(template, data)
    except Exception as e:  # msgpack / structure errors: the file is not these params
        raise CheckpointError(f"{where}: policy.msgpack is corrupt or mismatched ({e})") from None
    shapes = jax.tree_util.tree_map(jnp.shape, template)
    if jax.tree_util.tree_map(jnp.shape, params) != shapes:
        raise CheckpointError(f"{where}: policy.msgpack does not match the network in meta.json")
    _refuse_non_finite(params, where)
    return params


def _brax_policy(meta: dict, data: bytes, where: str):
    require("brax", "a Brax-layout policy")
    from brax.training.agents.ppo import networks as ppo_networks

    nets, _ = _brax_template(meta)
    params = brax_from_bytes(meta, data, where)
    make = ppo_networks.make_inference_fn(nets)
    privileged = _privileged(meta["network"])

    def apply(params, obs):
        obs = jnp.asarray(obs, jnp.float32)
        key = jax.random.PRNGKey(0)  # unused by the deterministic policy
        return make(params, deterministic=True)({"state": obs} if privileged else obs, key)[0]

    return apply, params


def sb3_to_bytes(model, vec_normalize=None) -> bytes:
    """Export an SB3 ``MlpPolicy`` actor (hidden layers + action head) as msgpack.

    With ``vec_normalize`` (a ``VecNormalize``), its observation statistics go along, so
    the exported function normalises observations exactly as in training.
    """
    require("flax", "a Brax-layout policy")
    from flax import serialization

    pol = model.policy
    layers = [m for m in pol.mlp_extractor.policy_net if hasattr(m, "weight")]
    layers.append(pol.action_net)
    weights = {
        str(i): {
            "w": m.weight.detach().cpu().numpy().T.astype(np.float32),
            "b": m.bias.detach().cpu().numpy().astype(np.float32),
        }
        for i, m in enumerate(layers)
    }
    if vec_normalize is not None:
        rms = vec_normalize.obs_rms
        weights["obs_norm"] = {
            "mean": np.asarray(rms.mean, np.float32),
            "var": np.asarray(rms.var, np.float32),
            "clip": np.float32(vec_normalize.clip_obs),
            "eps": np.float32(vec_normalize.epsilon),
        }
    return serialization.msgpack_serialize(check_finite_params(weights))


def _sb3_policy(meta: dict, data: bytes, where: str):
    require("flax", "a Brax-layout policy")
    from flax import serialization

    try:
        weights = serialization.msgpack_restore(data)
        norm = weights.pop("obs_norm", None)
        layers = [weights[str(i)] for i in range(len(weights))]
        mats = [(jnp.asarray(lay["w"]), jnp.asarray(lay["b"])) for lay in layers]
        if norm is not None:
            norm = {k: jnp.asarray(norm[k], jnp.float32) for k in ("mean", "var", "clip", "eps")}
    except Exception as e:
        raise CheckpointError(f"{where}: policy.msgpack is corrupt ({e})") from None
    _refuse_non_finite((mats, norm), where)
    sizes = [meta["obs_size"], *meta["network"]["policy_hidden"], meta["action_size"]]
    if [w.shape for w, _ in mats] != list(zip(sizes[:-1], sizes[1:], strict=True)):
        raise CheckpointError(f"{where}: policy.msgpack does not match the network in meta.json")
    act = _ACT[meta["network"]["activation"]]

    def apply(weights, obs):
        mats, norm = weights
        h = jnp.asarray(obs, jnp.float32)
        if norm is not None:  # SB3 VecNormalize: clip((obs - mean) / sqrt(var + eps))
            clip = norm["clip"]
            h = jnp.clip((h - norm["mean"]) / jnp.sqrt(norm["var"] + norm["eps"]), -clip, clip)
        for w, b in mats[:-1]:
            h = act(h @ w + b)
        w, b = mats[-1]
        return jnp.clip(h @ w + b, -1.0, 1.0)  # SB3 clips Box actions to the bounds

    return apply, (mats, norm)


def _refuse_non_finite(tree, where: str) -> None:
    """A policy whose weights hold NaN or inf (a diverged run) is refused, not flown."""
    for leaf in jax.tree_util.tree_leaves(tree):
        a = np.asarray(leaf)
        if np.issubdtype(a.dtype, np.number) and not np.all(np.isfinite(a)):
            raise CheckpointError(
                f"{where}: policy.msgpack holds non-finite weights (the run diverged)"
            )


def load_policy(path: str | os.PathLike, trainer: str | None = None, task: str | None = None):
    """Load a trained policy from a run folder (its newest checkpoint) or a checkpoint.

    Args:
        path: run folder or checkpoint folder.
        trainer: if given, require this trainer ("brax" / "sb3" / "apg").
        task: if given, require this task ("hover" / "track").

    Raises:
        CheckpointError: missing, corrupt, or from another trainer / task.
    """
    ckpt = resolve_checkpoint(path)
    meta = read_meta(ckpt, trainer, task)
    data = read_file(ckpt, "policy.msgpack")
    where = f"checkpoint {str(ckpt)!r}"
    if meta["trainer"] in ("brax", "apg"):  # APG saves Brax's network layout
        apply, weights = _brax_policy(meta, data, where)
    elif meta["trainer"] == "sb3":
        apply, weights = _sb3_policy(meta, data, where)
    else:
        raise CheckpointError(f"{where}: unknown trainer {meta['trainer']!r}")
    fn = jax.jit(functools.partial(apply, weights))
    return Policy(fn=fn, meta={**meta, "path": str(ckpt)}, apply=apply, weights=weights)
