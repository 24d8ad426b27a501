"""DeepExplainer, ExactExplainer and IntegratedGradients against the reference tools: the
fixtures' values (shap 0.51, captum 0.9 on torch, see tools/mlp_fixtures.py and
tools/sb3_fixtures.py) and shap run here on torch models."""

import json
import pickle

import numpy as np
import pytest
import torch

import embexplain
import shap
from conftest import FIXTURES, assert_close_to_reference, read_expected, read_table

MLP_CASES = sorted(p.name for p in (FIXTURES / "mlp").iterdir() if (p / "deepshap.csv").exists())


def _case(name):
    d = FIXTURES / "mlp" / name
    _, bg = read_table(d / "background.csv")
    _, x = read_table(d / "inputs.csv")
    meta = json.loads((d / "meta.json").read_text())
    norm = d / "vec_normalize.pkl"
    return d, bg, x, meta, (str(norm) if norm.exists() else None)


@pytest.mark.parametrize("case", MLP_CASES)
def test_deepshap_matches_shap_fixture(case):
    d, bg, x, meta, norm = _case(case)
    e = embexplain.DeepExplainer(str(d / "model.safetensors"), bg, obs_normalization=norm)
    phi = e.shap_values(x)
    want, base, _ = read_expected(d / "deepshap.csv")
    assert phi.dtype == np.float64 and phi.shape == want.shape
    assert_close_to_reference(phi, want, f"{case} deepshap")
    np.testing.assert_allclose(e.expected_value, base[0], rtol=1e-5, atol=1e-6)
    assert e.expected_value.dtype == np.float32 and e.expected_value.shape == (want.shape[2],)


# Exact Shapley costs 2^features passes over the whole background per row: the first 16 rows of
# a case (lunarlander_dqn_trained has 150 rows over 200 references, two minutes for all of them).
EXACT_ROWS = 16


@pytest.mark.parametrize("case", [c for c in MLP_CASES if (FIXTURES / "mlp" / c / "exact.csv").exists()])
def test_exact_matches_shap_fixture(case):
    d, bg, x, meta, norm = _case(case)
    e = embexplain.ExactExplainer(str(d / "model.safetensors"), bg, obs_normalization=norm)
    want, _, _ = read_expected(d / "exact.csv")
    assert_close_to_reference(e.shap_values(x[:EXACT_ROWS]), want[:EXACT_ROWS], f"{case} exact")


@pytest.mark.parametrize("case", [c for c in MLP_CASES if (FIXTURES / "mlp" / c / "ig.csv").exists()])
def test_integrated_gradients_match_captum_fixture(case):
    d, bg, x, meta, norm = _case(case)
    baseline = np.asarray(meta["ig"]["baseline"], dtype=np.float32) if "ig" in meta else bg.mean(0)
    ig = embexplain.IntegratedGradients(str(d / "model.safetensors"), baseline=baseline, steps=50, obs_normalization=norm)
    want, _, _ = read_expected(d / "ig.csv")
    assert_close_to_reference(ig.shap_values(x), want, f"{case} ig")
    # captum's shape: one output per call
    a = ig.attribute(x, target=want.shape[2] - 1)
    assert a.shape == want.shape[:2]
    assert_close_to_reference(a, want[:, :, -1], f"{case} ig attribute")


def _sequential(sizes, act, seed):
    torch.manual_seed(seed)
    mods = []
    for i in range(len(sizes) - 1):
        mods.append(torch.nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            mods.append(act())
    return torch.nn.Sequential(*mods).eval()


@pytest.mark.parametrize(
    "sizes,act,seed",
    [
        ([4, 64, 64, 2], torch.nn.Tanh, 0),
        ([8, 128, 64, 32, 4], torch.nn.ReLU, 1),
        ([6, 32, 1], torch.nn.Sigmoid, 2),
        ([5, 16, 16, 3], torch.nn.ReLU, 3),
    ],
)
def test_deepshap_on_torch_sequential_equals_shap_live(sizes, act, seed):
    """The torch object itself: same shape, dtype, output order and expected value as shap."""
    net = _sequential(sizes, act, seed)
    g = torch.Generator().manual_seed(100 + seed)
    bg = torch.randn(40, sizes[0], generator=g)
    x = torch.randn(12, sizes[0], generator=g)
    ref = shap.DeepExplainer(net, bg)
    want = ref.shap_values(x)
    mine = embexplain.DeepExplainer(net, bg)
    got = mine.shap_values(x)
    assert type(got) is type(want) and got.shape == want.shape and got.dtype == want.dtype
    assert_close_to_reference(got, want, f"{sizes} {act.__name__}")
    ev_ref = np.asarray(ref.expected_value)
    assert mine.expected_value.shape == ev_ref.shape and mine.expected_value.dtype == ev_ref.dtype
    np.testing.assert_allclose(mine.expected_value, ev_ref, rtol=1e-5, atol=1e-6)
    # numpy input gives the same values as tensors
    np.testing.assert_array_equal(embexplain.DeepExplainer(net, bg.numpy()).shap_values(x.numpy()), got)


def _bn(n, g):
    """An eval-mode BatchNorm1d with running statistics and affine parameters drawn from ``g``."""
    m = torch.nn.BatchNorm1d(n)
    with torch.no_grad():
        m.running_mean.copy_(torch.randn(n, generator=g) * 0.5)
        m.running_var.copy_(torch.rand(n, generator=g) + 0.5)
        m.weight.copy_(torch.rand(n, generator=g) + 0.5)
        m.bias.copy_(torch.randn(n, generator=g) * 0.2)
    return m


@pytest.mark.parametrize(
    "modules,seed",
    [
        (lambda g: [torch.nn.Linear(5, 16), torch.nn.LeakyReLU(0.05), torch.nn.Linear(16, 8), torch.nn.ELU(0.7), torch.nn.Linear(8, 2)], 10),
        (lambda g: [torch.nn.Linear(5, 16), torch.nn.SELU(), torch.nn.Linear(16, 8), torch.nn.GELU(), torch.nn.Linear(8, 3)], 11),
        (lambda g: [torch.nn.Linear(5, 16), torch.nn.GELU(approximate="tanh"), torch.nn.Linear(16, 8), torch.nn.Softplus(2.0, 4.0), torch.nn.Linear(8, 2)], 12),
        (lambda g: [_bn(5, g), torch.nn.Linear(5, 16), _bn(16, g), torch.nn.SiLU(), torch.nn.Linear(16, 8), torch.nn.Hardtanh(), _bn(8, g), torch.nn.Linear(8, 2)], 13),
    ],
)
def test_more_layers_on_torch_sequential_equal_shap_live(modules, seed):
    """LeakyReLU, ELU, SELU, GELU (both forms), Softplus, SiLU, Hardtanh and folded BatchNorm1d
    from the torch object, against shap on the same object. shap lists no handler for SiLU and
    Hardtanh: its own rescale rule (nonlinear_1d) is registered for them, as the fixtures do."""
    from shap.explainers._deep import deep_pytorch

    for name in ("SiLU", "Hardtanh"):
        deep_pytorch.op_handler.setdefault(name, deep_pytorch.nonlinear_1d)
    torch.manual_seed(seed)
    g = torch.Generator().manual_seed(200 + seed)
    net = torch.nn.Sequential(*modules(g)).eval()
    bg = torch.randn(30, 5, generator=g)
    x = torch.randn(10, 5, generator=g) * 1.5
    want = shap.DeepExplainer(net, bg).shap_values(x)
    mine = embexplain.DeepExplainer(net, bg)
    got = mine.shap_values(x)
    assert got.shape == want.shape
    assert_close_to_reference(got, want, f"seed {seed}")
    with torch.no_grad():
        pred = net(x).numpy()
    # additivity against torch's own forward pass (the folded BatchNorm changes only roundings)
    np.testing.assert_allclose(mine.expected_value + got.sum(axis=1), pred, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize(
    "module,message",
    [
        (torch.nn.Hardtanh(-2.0, 2.0), "module 1 (Hardtanh, min_val=-2.0, max_val=2.0) is not supported (the defaults are)"),
        (torch.nn.Softmax(dim=1), "module 1 (Softmax) is not supported"),
        (torch.nn.PReLU(), "module 1 (PReLU) is not supported"),
    ],
)
def test_unsupported_modules_are_named(module, message):
    net = torch.nn.Sequential(torch.nn.Linear(3, 4), module, torch.nn.Linear(4, 1))
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)").replace(".", r"\.")):
        embexplain.DeepExplainer(net, np.zeros((2, 3), dtype=np.float32))


def test_batch_norm_at_the_end_is_refused():
    net = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.ReLU(), torch.nn.BatchNorm1d(4))
    with pytest.raises(ValueError, match=r"module 2 \(BatchNorm1d\) is not followed by a Linear layer"):
        embexplain.DeepExplainer(net.eval(), np.zeros((2, 3), dtype=np.float32))


def test_integrated_gradients_default_baseline_is_zeros_like_captum():
    from captum.attr import IntegratedGradients as CaptumIG

    net = _sequential([4, 32, 3], torch.nn.Tanh, 7)
    x = torch.randn(6, 4, generator=torch.Generator().manual_seed(5))
    want = CaptumIG(net).attribute(x, target=2, n_steps=50, method="gausslegendre").detach().numpy()
    got = embexplain.IntegratedGradients(net).attribute(x, target=2)
    assert got.shape == want.shape and got.dtype == want.dtype
    assert_close_to_reference(got, want, "ig zero baseline")


SB3 = {
    "ppo_cartpole": "PPO",
    "a2c_cartpole": "A2C",
    "dqn_cartpole": "DQN",
    "ppo_pendulum": "PPO",
    "sac_pendulum": "SAC",
    "td3_pendulum": "TD3",
}


@pytest.mark.parametrize("case", sorted(SB3))
def test_stable_baselines3_objects(case):
    """An SB3 model object, its policy, and its model.zip give the same network; where the
    fixture has shap's values (tools/sb3_fixtures.py), they match them."""
    import stable_baselines3 as sb3

    d = FIXTURES / "sb3" / case
    _, bg = read_table(d / "background.csv")
    _, x = read_table(d / "inputs.csv")
    model = getattr(sb3, SB3[case]).load(str(d / "model.zip"), device="cpu")
    from_path = embexplain.DeepExplainer(str(d / "model.zip"), bg).shap_values(x)
    from_model = embexplain.DeepExplainer(model, bg).shap_values(x)
    from_policy = embexplain.DeepExplainer(model.policy, bg).shap_values(x)
    np.testing.assert_array_equal(from_model, from_path)
    if SB3[case] != "A2C":  # a bare A2C policy is read as PPO's: the same class and layout
        np.testing.assert_array_equal(from_policy, from_path)
    if (d / "deepshap.csv").exists():
        want, _, _ = read_expected(d / "deepshap.csv")
        assert_close_to_reference(from_model, want, f"{case} deepshap")


def test_vec_normalize_object_equals_its_pickle():
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    d = FIXTURES / "mlp" / "sb3_ppo_cartpole_vecnorm"
    _, bg = read_table(d / "background.csv")
    _, x = read_table(d / "inputs.csv")
    venv = VecNormalize.load(str(d / "vec_normalize.pkl"), DummyVecEnv([lambda: gym.make("CartPole-v1")]))
    model = PPO.load(str(d / "model.zip"), device="cpu")
    a = embexplain.DeepExplainer(model, bg, obs_normalization=venv).shap_values(x)
    b = embexplain.DeepExplainer(str(d / "model.zip"), bg, obs_normalization=str(d / "vec_normalize.pkl")).shap_values(x)
    np.testing.assert_array_equal(a, b)
    want, _, _ = read_expected(d / "deepshap.csv")
    assert_close_to_reference(a, want, "vecnorm deepshap")


def test_threads_give_the_same_values():
    d, bg, x, _, _ = _case("lunarlander_dqn")
    xs = np.repeat(x, 8, axis=0)
    one = embexplain.DeepExplainer(str(d / "model.safetensors"), bg, n_threads=1).shap_values(xs)
    two = embexplain.DeepExplainer(str(d / "model.safetensors"), bg, n_threads=2).shap_values(xs)
    every = embexplain.DeepExplainer(str(d / "model.safetensors"), bg).shap_values(xs, n_threads=0)
    np.testing.assert_array_equal(one, two)
    np.testing.assert_array_equal(one, every)


def test_explainers_pickle():
    d, bg, x, _, _ = _case("cartpole_ppo")
    e = embexplain.DeepExplainer(str(d / "model.safetensors"), bg)
    e2 = pickle.loads(pickle.dumps(e))
    np.testing.assert_array_equal(e.shap_values(x), e2.shap_values(x))
