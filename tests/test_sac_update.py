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
