"""Dense networks from what a user has in Python: a file, a ``torch.nn.Sequential``, or a
stable-baselines3 model or policy. The weights are taken out in Python and handed to embex-io,
which builds and checks the same network the CLI reads from a file and the firmware runs."""

import os

import numpy as np

from . import _embex

# torch module class name -> embex activation (applied to the preceding Linear's output).
_ACTIVATIONS = {"ReLU": "relu", "Tanh": "tanh", "Sigmoid": "sigmoid", "Identity": "identity"}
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
    module applies to the Linear before it; anything else is refused with one line."""
    layers = []
    for i, m in enumerate(seq):
        name = type(m).__name__
        if name == "Linear":
            w = _numpy(m.weight)
            b = _numpy(m.bias) if m.bias is not None else np.zeros(w.shape[0], dtype=np.float32)
            layers.append([w, b, "identity"])
        elif name in _ACTIVATIONS:
            if not layers or layers[-1][2] != "identity":
                raise ValueError(f"{label}: module {i} ({name}) does not follow a Linear layer")
            layers[-1][2] = _ACTIVATIONS[name]
        elif name == "Sequential":
            inner = sequential_layers(m, f"{label}[{i}]")
            layers.extend(inner)
        elif name in _PASS:
            if name == "Flatten" and layers:
                raise ValueError(f"{label}: module {i} (Flatten) after a Linear layer is not supported")
        else:
            raise ValueError(
                f"{label}: module {i} ({name}) is not supported; embex explains Sequentials of "
                "Linear, ReLU, Tanh, Sigmoid and Identity layers"
            )
    if not layers:
        raise ValueError(f"{label}: no Linear layers")
    return [tuple(layer) for layer in layers]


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
            activation = _ACTIVATIONS[n]
            break
        if n not in ("Linear",) and n not in _PASS:
            raise ValueError(f"{label}: activation {n} is not supported (identity, relu, tanh, sigmoid)")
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
