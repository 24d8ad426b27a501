"""Dense networks from what a user has in Python: a file, a ``torch.nn.Sequential``, or a
stable-baselines3 model or policy. The weights are taken out in Python and handed to embex-io,
which builds and checks the same network the CLI reads from a file and the firmware runs."""

import os

import numpy as np

from . import _embex

# torch module class name -> embex activation (applied to the preceding Linear's output), from
# the module's own parameters: the spelling embex-core's Activation::from_name reads.
_ACTIVATIONS = {
    "ReLU": lambda m: "relu",
    "Tanh": lambda m: "tanh",
    "Sigmoid": lambda m: "sigmoid",
    "Identity": lambda m: "identity",
    "LeakyReLU": lambda m: f"leaky_relu({float(m.negative_slope)!r})",
    "ELU": lambda m: f"elu({float(m.alpha)!r})",
    "SELU": lambda m: "selu",
    "SiLU": lambda m: "silu",
    "GELU": lambda m: {"none": "gelu", "tanh": "gelu_tanh"}.get(getattr(m, "approximate", "none")),
    "Softplus": lambda m: f"softplus({float(m.beta)!r}, {float(m.threshold)!r})",
    "Hardtanh": lambda m: "hardtanh" if (float(m.min_val), float(m.max_val)) == (-1.0, 1.0) else None,
}
_SUPPORTED = "Linear, BatchNorm1d, Dropout, Flatten, " + ", ".join(_ACTIVATIONS)


def _activation(m, label, i):
    """The embex spelling of activation module ``m`` (module ``i`` of ``label``)."""
    name = type(m).__name__
    spec = _ACTIVATIONS[name](m)
    if spec is None:
        detail = {
            "GELU": f"approximate={getattr(m, 'approximate', None)!r}",
            "Hardtanh": f"min_val={m.min_val}, max_val={m.max_val}",
        }.get(name, "")
        raise ValueError(f"{label}: module {i} ({name}, {detail}) is not supported (the defaults are)")
    return spec


def _batch_norm(m, label, i):
    """``(scale, shift)`` of an eval-mode ``BatchNorm1d`` (``y = scale * x + shift``), in f64."""
    if not getattr(m, "track_running_stats", True) or m.running_mean is None:
        raise ValueError(f"{label}: module {i} (BatchNorm1d) keeps no running statistics; eval mode needs them")
    mean = _numpy(m.running_mean).astype(np.float64)
    var = _numpy(m.running_var).astype(np.float64)
    scale = 1.0 / np.sqrt(var + float(m.eps))
    shift = -mean * scale
    if m.weight is not None:
        gamma = _numpy(m.weight).astype(np.float64)
        scale, shift = scale * gamma, shift * gamma
    if m.bias is not None:
        shift = shift + _numpy(m.bias).astype(np.float64)
    return scale, shift
# Modules that do nothing at inference on flat float inputs.
_PASS = {"Dropout", "Flatten"}

_SB3_ALGORITHMS = ("PPO", "A2C", "DQN", "SAC", "TD3")


def _is_path(model):
    return isinstance(model, (str, os.PathLike))


def _class_names(obj):
    return [c.__name__ for c in type(obj).__mro__]


def _module_of(obj):
    return type(obj).__module__ or ""


def _numpy(t):
    """A tensor (or array) as a C-contiguous float32 array."""
    if hasattr(t, "detach"):
        t = t.detach().cpu()
        if hasattr(t, "float"):
            t = t.float()
        t = t.numpy()
    return np.ascontiguousarray(t, dtype=np.float32)


def sequential_layers(seq, label):
    """``(weight, bias, activation)`` per Linear of a ``torch.nn.Sequential``: every activation
    module applies to the Linear before it; a ``BatchNorm1d`` (as in eval mode) is folded into
    the Linear before it when no activation comes between, else into the Linear after it;
    anything else is refused with one line."""
    layers = []
    pending = None  # a BatchNorm1d waiting for the next Linear: (scale, shift, module index)
    for i, m in _flat_modules(seq):
        name = type(m).__name__
        if name == "Linear":
            w = _numpy(m.weight).astype(np.float64)
            b = _numpy(m.bias).astype(np.float64) if m.bias is not None else np.zeros(w.shape[0])
            if pending is not None:
                scale, shift, j = pending
                if scale.shape[0] != w.shape[1]:
                    raise ValueError(f"{label}: module {j} (BatchNorm1d) has {scale.shape[0]} features, module {i} takes {w.shape[1]}")
                w, b, pending = w * scale[None, :], b + w @ shift, None
            layers.append([w, b, "identity", False])
        elif name in _ACTIVATIONS:
            if not layers or layers[-1][3] or pending is not None:
                raise ValueError(f"{label}: module {i} ({name}) does not follow a Linear layer")
            layers[-1][2] = _activation(m, label, i)
            layers[-1][3] = True
        elif name == "BatchNorm1d":
            scale, shift = _batch_norm(m, label, i)
            if pending is not None:
                raise ValueError(f"{label}: module {i} (BatchNorm1d) follows another BatchNorm1d")
            if layers and not layers[-1][3]:
                w, b = layers[-1][0], layers[-1][1]
                if scale.shape[0] != w.shape[0]:
                    raise ValueError(f"{label}: module {i} (BatchNorm1d) has {scale.shape[0]} features, the Linear before it {w.shape[0]}")
                layers[-1][0], layers[-1][1] = w * scale[:, None], b * scale + shift
            else:
                pending = (scale, shift, i)
        elif name in _PASS:
            if name == "Flatten" and layers:
                raise ValueError(f"{label}: module {i} (Flatten) after a Linear layer is not supported")
        else:
            raise ValueError(f"{label}: module {i} ({name}) is not supported; embex explains Sequentials of {_SUPPORTED}")
    if pending is not None:
        raise ValueError(f"{label}: module {pending[2]} (BatchNorm1d) is not followed by a Linear layer")
    if not layers:
        raise ValueError(f"{label}: no Linear layers")
    return [(np.ascontiguousarray(w, dtype=np.float32), np.ascontiguousarray(b, dtype=np.float32), act) for w, b, act, _ in layers]


def _flat_modules(seq, prefix=""):
    """``(index, module)`` of a Sequential with nested Sequentials flattened (``"2.1"``)."""
    for i, m in enumerate(seq):
        if type(m).__name__ == "Sequential":
            yield from _flat_modules(m, f"{prefix}{i}.")
        else:
            yield f"{prefix}{i}", m


def _space(space, label, what):
    name = type(space).__name__
    if name == "Discrete":
        return int(space.n), None, None
    if name == "Box":
        if what == "observation":
            return int(np.prod(space.shape)), None, None
        return None, [float(v) for v in np.asarray(space.low).reshape(-1)], [float(v) for v in np.asarray(space.high).reshape(-1)]
    raise ValueError(f"{label}: {what} space {name} is not supported (flat Box or Discrete)")


def _sb3_network(model, label):
    """A stable-baselines3 algorithm (PPO, A2C, DQN, SAC, TD3) or its policy."""
    names = _class_names(model)
    algorithm = next((a for a in _SB3_ALGORITHMS if a in names), None)
    policy = model
    if algorithm is not None:
        policy = model.policy
    else:
        pnames = _class_names(model)
        if "ActorCriticPolicy" in pnames:
            algorithm = "PPO"  # A2C's policy is the same class and layout
        elif "DQNPolicy" in pnames:
            algorithm = "DQN"
        elif "SACPolicy" in pnames:
            algorithm = "SAC"
        elif "TD3Policy" in pnames:
            algorithm = "TD3"
        else:
            raise ValueError(f"{label}: {type(model).__name__} is not a stable-baselines3 PPO, A2C, DQN, SAC or TD3 model or policy")
    observations, _, _ = _space(policy.observation_space, label, "observation")
    discrete, low, high = _space(policy.action_space, label, "action")
    if discrete is None and algorithm in ("PPO", "A2C") and getattr(policy, "squash_output", False):
        raise ValueError(f"{label}: squashed PPO/A2C outputs are not supported")
    # The activation of the explained part, read off its modules (activation_fn may be absent).
    net = {
        "PPO": lambda p: p.mlp_extractor.policy_net,
        "A2C": lambda p: p.mlp_extractor.policy_net,
        "DQN": lambda p: p.q_net.q_net,
        "SAC": lambda p: p.actor.latent_pi,
        "TD3": lambda p: p.actor.mu,
    }[algorithm](policy)
    activation = None
    for m in net:
        n = type(m).__name__
        if n in _ACTIVATIONS:
            activation = _activation(m, label, n)
            break
        if n not in ("Linear",) and n not in _PASS:
            raise ValueError(f"{label}: activation {n} is not supported ({', '.join(_ACTIVATIONS)})")
    tensors, skipped = {}, []
    for k, v in policy.state_dict().items():
        if v.is_floating_point():
            tensors[k] = (list(v.shape), _numpy(v).reshape(-1))
        else:
            skipped.append(k)
    return _embex.Network.from_sb3(label, algorithm, observations, discrete, low, high, tensors, skipped, activation)


def _obs_normalization(network, norm, label):
    """``network`` with a ``VecNormalize`` stage in front: ``norm`` a path to its pickle, a
    ``VecNormalize`` object (or anything with its attributes), or ``None``."""
    if norm is None:
        return network
    if _is_path(norm):
        return network.with_obs_normalization_file(os.fspath(norm))
    if not getattr(norm, "norm_obs", True):
        return network
    rms = getattr(norm, "obs_rms", None)
    if rms is None:
        raise ValueError(f"{label}: obs_normalization must be a VecNormalize (with obs_rms) or a path to its pickle")
    clip = float(getattr(norm, "clip_obs", float("inf")))
    eps = float(getattr(norm, "epsilon", 1e-8))
    mean = [float(v) for v in np.asarray(rms.mean, dtype=np.float64).reshape(-1)]
    var = [float(v) for v in np.asarray(rms.var, dtype=np.float64).reshape(-1)]
    return network.with_obs_normalization(f"<{type(norm).__name__}>", mean, var, eps, clip)


def to_network(model, activation=None, obs_normalization=None):
    """An ``_embex.Network`` for ``model``: a path (safetensors, SB3 zip, ONNX), a
    ``torch.nn.Sequential``, or a stable-baselines3 model or policy; ``obs_normalization`` a
    ``VecNormalize`` or the path of its pickle."""
    if isinstance(model, _embex.Network):
        return _obs_normalization(model, obs_normalization, model.label)
    if _is_path(model):
        label = os.fspath(model)
        net = _embex.Network.load(label, activation, None)
    else:
        label = f"<{type(model).__module__}.{type(model).__name__}>"
        if _module_of(model).startswith("stable_baselines3"):
            net = _sb3_network(model, label)
        elif "Sequential" in _class_names(model) and "Module" in _class_names(model):
            # Dropout is skipped: the network is explained as in eval mode.
            net = _embex.Network.from_layers(label, "torch.nn.Sequential", sequential_layers(model, label))
        else:
            raise ValueError(
                f"{label}: not a model embex reads (a path, a torch.nn.Sequential, or a "
                "stable-baselines3 PPO/A2C/DQN/SAC/TD3 model or policy)"
            )
    return _obs_normalization(net, obs_normalization, label)
