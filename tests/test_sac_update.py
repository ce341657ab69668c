"""The lean SAC update (spotbench.train.sac_update) against SB3's own, on the same batch.

Both start from one model's state (weights, optimizers, replay buffer, random generators) and take
the same gradient steps; with the lean update in float32 every parameter must come out as SB3's
to float rounding, so the hand-written gradients are SB3's gradients. In bfloat16 the result must
stay close (the precision's rounding, not another algorithm)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from spotbench.train.builders import build
from spotbench.train.precision import fast_bfloat16
from spotbench.train.spec import TrainSpec

STEPS = 3


def _params(model) -> list[torch.Tensor]:  # noqa: ANN001
    return [p.detach().clone() for p in model.policy.parameters()] + [model.log_ent_coef.detach().clone()]


@pytest.fixture(scope="module")
def filled():
    """A SmoothSAC with 400 steps in its buffer, past its actor delay, and its state to restore."""
    spec = TrainSpec.create(
        "sac",
        "flat-contact",
        0,
        1000,
        horizon=50,
        hyperparams={"learning_starts": 400, "buffer_size": 2000, "actor_delay": 0, "update": "sb3"},
    )
    model, env = build(spec, spec.config, None)
    model.learn(400)
    state = {
        "policy": copy.deepcopy(model.policy.state_dict()),
        "log_ent_coef": model.log_ent_coef.detach().clone(),
        "optimizers": [copy.deepcopy(o.state_dict()) for o in (model.actor.optimizer, model.critic.optimizer)],
        "ent_optimizer": copy.deepcopy(model.ent_coef_optimizer.state_dict()),
    }
    yield model, state
    env.close()


def _after(model, state, update: str, precision: str) -> list[torch.Tensor]:  # noqa: ANN001
    """The parameters after STEPS gradient steps from `state` with the given update."""
    model.policy.load_state_dict(state["policy"])
    with torch.no_grad():
        model.log_ent_coef.copy_(state["log_ent_coef"])
    for optimizer, saved in zip((model.actor.optimizer, model.critic.optimizer), state["optimizers"]):
        optimizer.load_state_dict(saved)
    model.ent_coef_optimizer.load_state_dict(state["ent_optimizer"])
    model.update, model.precision = update, precision
    np.random.seed(1)
    torch.manual_seed(1)
    for _ in range(STEPS):
        model.train(gradient_steps=1, batch_size=64)
    return _params(model)


def test_lean_float32_update_is_sb3s(filled):
    model, state = filled
    before = _params(model)
    reference = _after(model, state, "sb3", "float32")
    lean = _after(model, state, "lean", "float32")
    for start, ref, ours in zip(before, reference, lean):
        assert not torch.equal(start, ref) or start.numel() == 1 and model.actor_delay > 0
        torch.testing.assert_close(ours, ref, rtol=1e-4, atol=1e-6)


def test_lean_bfloat16_update_stays_near_sb3s(filled):
    """bfloat16 products change each step by the precision's rounding: the parameters' moves
    agree with SB3's in direction and size."""
    model, state = filled
    start = [p.clone() for p in _after(model, state, "sb3", "float32")]
    model.policy.load_state_dict(state["policy"])
    initial = _params(model)
    reference = _after(model, state, "sb3", "float32")
    low = _after(model, state, "lean", "bfloat16")
    assert all(torch.equal(a, b) for a, b in zip(start, reference)), "the reference is reproducible"
    moved = torch.cat([(r - i).flatten() for r, i in zip(reference, initial)])
    moved_low = torch.cat([(r - i).flatten() for r, i in zip(low, initial)])
    cosine = torch.nn.functional.cosine_similarity(moved, moved_low, dim=0)
    assert cosine > 0.95
    assert moved_low.norm() == pytest.approx(float(moved.norm()), rel=0.1)


def test_lean_update_refuses_what_it_does_not_implement():
    from spotbench.train.sac import SmoothSAC

    with pytest.raises(ValueError, match="float32 only"):
        SmoothSAC("MlpPolicy", "Pendulum-v1", update="sb3", precision="bfloat16")
    with pytest.raises(ValueError, match="choose from"):
        SmoothSAC("MlpPolicy", "Pendulum-v1", update="fast")


def test_precision_auto_is_bfloat16_exactly_where_the_cpu_multiplies_it_natively(capsys):
    from spotbench.train.precision import FAST_BF16_CPU_FLAGS, cpu_flags, resolve_precision

    fast = bool(cpu_flags() & FAST_BF16_CPU_FLAGS)
    assert resolve_precision("auto", "cpu") == ("bfloat16" if fast else "float32")
    assert resolve_precision("float32", "cpu") == "float32"
    if not torch.cuda.is_available():  # a device without fast bfloat16: float32, said once
        assert resolve_precision("auto", "cuda") == "float32"
        assert resolve_precision("auto", "cuda") == "float32"
        assert capsys.readouterr().err.count("no fast bfloat16") == 1


def test_a_runs_config_records_the_precision_it_trained_at(tmp_path):
    """The resolved precision, never 'auto', goes into config.json; SB3's update is float32."""
    import json

    from spotbench.cli import main
    from spotbench.train.precision import resolve_precision

    common = ["train", "--algo", "sac", "--steps", "120", "--eval-every", "120", "--eval-episodes", "1"]
    common += ["--horizon", "40", "--set", "learning_starts=60", "--no-progress"]
    assert main([*common, "--out", str(tmp_path / "lean")]) == 0
    assert main([*common, "--set", "update=sb3", "--out", str(tmp_path / "sb3")]) == 0
    lean = json.loads((tmp_path / "lean" / "config.json").read_text())["hyperparams"]
    sb3 = json.loads((tmp_path / "sb3" / "config.json").read_text())["hyperparams"]
    assert (lean["update"], lean["precision"]) == ("lean", resolve_precision("auto", "cpu"))
    assert (sb3["update"], sb3["precision"]) == ("sb3", "float32")
    assert main([*common, "--set", "update=sb3", "--set", "precision=bfloat16", "--out", str(tmp_path / "x")]) == 2
    assert main([*common, "--set", "precision=half", "--out", str(tmp_path / "y")]) == 2


needs_native_bf16 = pytest.mark.skipif(
    not fast_bfloat16("cpu"),
    reason="compares with the native bfloat16 product, which this CPU lacks",
)


@needs_native_bf16
@pytest.mark.parametrize("shape", [(256, 256, 256), (768, 256, 256), (256, 270, 256)])
def test_a_bfloat16_product_computed_in_float32_is_the_native_one_up_to_the_order_of_its_sums(shape):
    """Issue #30. Each entry of the two differs only where the float32 sums, taken in another
    order, fall on opposite sides of a bfloat16 rounding boundary: by at most one bfloat16 step
    (2^-8 relative) plus the float32 sums' own error (m * 2^-24 of the sum of |a_i b_i|)."""
    from spotbench.train.sac_update import bfloat16_in_float32

    n, m, p = shape
    generator = torch.Generator().manual_seed(n + m)
    a = torch.randn(n, m, generator=generator).bfloat16()
    b = torch.randn(m, p, generator=generator).bfloat16()
    native = torch.mm(a, b).float()
    ours = bfloat16_in_float32(a.unsqueeze(0), b.unsqueeze(0))[0].float()
    scale = a.float().abs() @ b.float().abs()
    bound = 2.0**-8 * (native.abs() + ours.abs()) + m * 2.0**-24 * scale
    assert bool(((native - ours).abs() <= bound).all())
    assert float((native != ours).float().mean()) < 1e-3  # nearly every entry is the same number


@needs_native_bf16
def test_the_bfloat16_update_computed_in_float32_takes_the_native_ones_steps(filled, monkeypatch):
    """The whole lean update with its bfloat16 products computed in float32 (what a CPU without
    native bfloat16 runs) against the native products, from one state: the same steps to
    bfloat16's rounding."""
    from spotbench.train.precision import BF16_PRODUCTS_VARIABLE, emulated_bfloat16

    model, state = filled
    model.policy.load_state_dict(state["policy"])
    initial = _params(model)
    emulated_bfloat16.cache_clear()
    native = _after(model, state, "lean", "bfloat16")
    monkeypatch.setenv(BF16_PRODUCTS_VARIABLE, "float32")
    emulated_bfloat16.cache_clear()
    try:
        assert emulated_bfloat16()
        computed = _after(model, state, "lean", "bfloat16")
    finally:
        monkeypatch.delenv(BF16_PRODUCTS_VARIABLE)
        emulated_bfloat16.cache_clear()
    moved = torch.cat([(r - i).flatten() for r, i in zip(native, initial)])
    moved_ours = torch.cat([(r - i).flatten() for r, i in zip(computed, initial)])
    assert float(torch.nn.functional.cosine_similarity(moved, moved_ours, dim=0)) > 0.999
    assert moved_ours.norm() == pytest.approx(float(moved.norm()), rel=0.01)


def test_an_unknown_bfloat16_products_setting_is_refused_in_one_line(monkeypatch):
    from spotbench.errors import UsageError
    from spotbench.train.precision import BF16_PRODUCTS_VARIABLE, emulated_bfloat16

    monkeypatch.setenv(BF16_PRODUCTS_VARIABLE, "fast")
    emulated_bfloat16.cache_clear()
    try:
        with pytest.raises(UsageError, match=r"SPOTBENCH_BFLOAT16_PRODUCTS='fast': choose one of float32, torch"):
            emulated_bfloat16()
    finally:
        monkeypatch.delenv(BF16_PRODUCTS_VARIABLE)
        emulated_bfloat16.cache_clear()
