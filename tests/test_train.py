"""Training end to end with real environments: each algorithm, resume after a real kill, the ARS
zero policy, bad input. Budgets are tiny; the hyperparameters not overridden are Table 1's."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from spotbench.cli import main
from spotbench.envs.config import env_config_for
from spotbench.envs.rollout import evaluate_policy, open_loop_policy, summarize
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.machine import cpu_record
from spotbench.train.hyperparams import TABLE1, params_for
from spotbench.train.policies import load_policy
from spotbench.train.runner import train

SMALL = {
    "ars": ({"n_delta": 4, "n_top": 2}, 1600),
    "sac": ({"learning_starts": 200, "buffer_size": 5000, "checkpoint_every": 400}, 1000),
    "ppo": ({"rollout_length": 512, "batch_size": 128}, 2048),
}


def _curve(run: Path) -> list[dict[str, float]]:
    with open(run / "learning_curve.csv") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


@pytest.mark.parametrize("algo", ["ars", "sac", "ppo"])
def test_each_algorithm_trains_writes_curve_and_model_and_reloads(algo, tmp_path):
    overrides, steps = SMALL[algo]
    run = train(
        algo,
        "flat-no-contact",
        0,
        steps,
        tmp_path / algo,
        workers=2,
        eval_every=steps // 2,
        eval_episodes=2,
        horizon=50,
        hyperparams=overrides,
        progress=False,
    )
    rows = _curve(run)
    status = json.loads((run / "status.json").read_text())
    if algo == "ars":  # whole updates only, never past the budget (one update is at most 400 steps)
        assert steps - 400 < status["env_steps"] <= steps
    else:
        assert status["env_steps"] >= steps
    assert rows[0]["env_steps"] < steps // 2 and rows[-1]["env_steps"] == status["env_steps"]
    assert all(np.isfinite(r["return_mean"]) for r in rows)
    assert len({r["baseline_return"] for r in rows}) == 1
    config = json.loads((run / "config.json").read_text())
    assert config["algo"] == algo and config["env"]["horizon"] == 50 and "torch" in config["versions"]
    assert status["state"] == "finished" and status["wall_s"] > 0 and status["cpu"] == cpu_record()
    policy = load_policy(run)
    env = SpotMicroEnv(config=env_config_for("flat-no-contact", 50))
    try:
        obs, _ = env.reset(seed=0)
        action = policy(obs)
        assert action.shape == (14,) and np.all(np.abs(action) <= 1.0)
    finally:
        env.close()
    if algo == "sac":  # Table 1's model snapshots, every checkpoint_every steps
        assert {p.name for p in (run / "snapshots").iterdir()} == {"sac_400_steps.zip", "sac_800_steps.zip"}


def test_ars_zero_policy_reproduces_the_open_loop_return(tmp_path):
    run = train(
        "ars",
        "flat-contact",
        3,
        400,
        tmp_path / "ars",
        workers=1,
        eval_every=400,
        eval_episodes=3,
        horizon=50,
        hyperparams={"n_delta": 2, "n_top": 1},
        progress=False,
    )
    first = _curve(run)[0]
    assert first["return_mean"] == first["baseline_return"]
    env = SpotMicroEnv(config=env_config_for("flat-contact", 50))
    try:
        seeds = json.loads((run / "config.json").read_text())["eval_seeds"]
        assert summarize(evaluate_policy(env, open_loop_policy(), seeds))["return_mean"] == first["baseline_return"]
    finally:
        env.close()


def test_table1_is_the_default():
    ars, sac, ppo = TABLE1["ars"], TABLE1["sac"], TABLE1["ppo"]
    assert (ars.n_delta, ars.n_top, ars.learning_rate, ars.delta_std) == (64, 32, 0.02, 0.02)
    assert (
        sac.net_arch,
        sac.learning_rate,
        sac.initial_entropy_coefficient,
        sac.gamma,
        sac.tau,
        sac.buffer_size,
        sac.batch_size,
        sac.checkpoint_every,
    ) == ((256, 256), 3e-4, 0.1, 0.99, 0.01, 1_000_000, 256, 8192)
    assert (
        ppo.net_arch,
        ppo.rollout_length,
        ppo.n_epochs,
        ppo.batch_size,
        ppo.gamma,
        ppo.gae_lambda,
        ppo.clip_range,
        ppo.learning_rate,
    ) == ((256, 256), 2048, 10, 256, 0.99, 0.95, 0.2, 3e-4)
    assert params_for("ppo", {"n_epochs": 3}).n_epochs == 3


def _cli(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "spotbench.cli", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def test_resume_after_a_real_kill_continues_the_step_count(tmp_path):
    out = tmp_path / "ppo"
    args = [
        "train",
        "--algo",
        "ppo",
        "--steps",
        "6144",
        "--out",
        str(out),
        "--workers",
        "1",
        "--eval-every",
        "1024",
        "--eval-episodes",
        "1",
        "--horizon",
        "40",
        "--set",
        "rollout_length=512",
        "--set",
        "batch_size=128",
        "--no-progress",
    ]
    proc = _cli(*args)
    deadline = time.time() + 120
    state = out / "checkpoint" / "state.json"
    while time.time() < deadline and not (state.is_file() and json.loads(state.read_text())["env_steps"] >= 2048):
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = json.loads(state.read_text())["env_steps"]
    assert 0 < killed_at < 6144
    before = _curve(out)
    refused = _cli(*args)
    assert refused.wait() == 2 and "--resume" in refused.stderr.read()
    resumed = _cli(*args, "--resume")
    assert resumed.wait(timeout=300) == 0, resumed.stderr.read()
    after = _curve(out)
    steps = [r["env_steps"] for r in after]
    assert steps == sorted(steps) and steps[-1] >= 6144
    kept = [r for r in before if r["env_steps"] <= killed_at]
    assert after[: len(kept)] == kept
    assert json.loads((out / "status.json").read_text())["env_steps"] >= 6144


def test_bad_input_is_one_line_and_overwrites_nothing(tmp_path, capsys):
    assert main(["train", "--algo", "dqn", "--out", str(tmp_path / "x")]) == 2
    assert main(["train", "--algo", "ars", "--steps", "-1", "--out", str(tmp_path / "x")]) == 2
    assert main(["train", "--algo", "ars", "--out", str(tmp_path / "x"), "--set", "n_dlta=3"]) == 2
    assert main(["train", "--algo", "ars", "--steps", "1000", "--out", str(tmp_path / "x")]) == 2  # < one update
    assert not (tmp_path / "x").exists()
    run = train(
        "ppo",
        "flat-contact",
        0,
        256,
        tmp_path / "done",
        workers=1,
        eval_episodes=1,
        horizon=20,
        hyperparams={"rollout_length": 128, "batch_size": 64},
        progress=False,
    )
    snapshot = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    capsys.readouterr()
    same = ["--set", "rollout_length=128", "--set", "batch_size=64", "--workers", "1", "--eval-episodes", "1"]
    assert main(["train", "--algo", "ppo", "--steps", "256", "--out", str(run), "--horizon", "20", *same]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "finished run" in err[0]
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == snapshot


def test_resume_refuses_a_run_of_another_spec_before_touching_it(tmp_path, capsys):
    """A finished ARS run is not a finished SAC run: --resume with another algorithm, seed or
    budget is refused with one line, and nothing in the directory changes."""
    overrides, steps = SMALL["ars"]
    run = train(
        "ars",
        "flat-contact",
        0,
        steps,
        tmp_path / "ars",
        workers=1,
        eval_episodes=1,
        horizon=50,
        hyperparams=overrides,
        progress=False,
    )
    snapshot = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    capsys.readouterr()
    base = ["train", "--out", str(run), "--horizon", "50", "--eval-episodes", "1", "--resume", "--no-progress"]
    ars = ["--algo", "ars", "--set", "n_delta=4", "--set", "n_top=2", "--steps", str(steps)]
    for changed in (
        ["--algo", "sac", "--steps", str(steps)],
        [*ars, "--seed", "7"],
        [*ars[:-1], str(2 * steps)],
        [*ars, "--terrain", "rough"],
    ):
        assert main([*base, *changed]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "different" in err[0], err
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == snapshot
    assert main([*base, *ars]) == 0  # the same spec is accepted as finished
    config = json.loads((run / "config.json").read_text())
    for field in ("engine", "perturbations"):  # recorded before the env had them: taken at their defaults
        del config["env"][field]
    (run / "config.json").write_text(json.dumps(config))
    assert main([*base, *ars]) == 0
    config["env"]["perturbations"] = {"payload_mass": 0.5}  # a field recorded otherwise is compared
    (run / "config.json").write_text(json.dumps(config))
    assert main([*base, *ars]) == 2 and "different env" in capsys.readouterr().err


def test_invalid_threads_are_refused_before_anything_is_written(tmp_path):
    assert main(["train", "--algo", "ppo", "--threads", "0", "--out", str(tmp_path / "t")]) == 2
    assert not (tmp_path / "t").exists()


def test_table1_arrives_in_the_objects_that_train():
    """What SB3 and sb3-contrib are actually given: PPO's 2048-step rollout split over the
    workers, SAC's initial entropy coefficient, tau, batch and initial std, ARS's directions."""
    import torch

    from spotbench.train.builders import build
    from spotbench.train.spec import TrainSpec

    for algo, workers in (("ppo", 2), ("sac", 1), ("ars", 1)):
        spec = TrainSpec.create(algo, "flat-contact", 0, 200_000, workers=workers, horizon=50)
        model, env = build(spec, spec.config, None)
        try:
            if algo == "ppo":
                assert model.n_steps * model.n_envs == 2048 and model.n_envs == 2
                assert (model.n_epochs, model.batch_size, model.gamma, model.gae_lambda) == (10, 256, 0.99, 0.95)
                assert torch.exp(model.policy.log_std).detach().numpy() == pytest.approx(spec.params.initial_action_std)
            elif algo == "sac":
                assert float(torch.exp(model.log_ent_coef.detach())) == pytest.approx(0.1)
                assert (model.tau, model.batch_size, model.buffer_size, model.gamma) == (0.01, 256, 1_000_000, 0.99)
                assert float(model.actor.log_std.bias.detach().exp().mean()) == pytest.approx(
                    spec.params.initial_action_std
                )
                assert model.target_entropy == pytest.approx(spec.params.target_entropy_per_action * 14)
                assert type(model.replay_buffer).__name__ == "NStepReplayBuffer" and model.n_steps == 5
            else:
                assert (model.n_delta, model.n_top, model.delta_std_schedule(1.0)) == (64, 32, 0.02)
            assert model.get_vec_normalize_env() is not None, "every algorithm sees normalized observations"
        finally:
            env.close()


def test_sacs_actor_waits_for_its_critic():
    """SmoothSAC: during the first actor_delay gradient steps the critic learns and the
    actor (and entropy coefficient) do not move; with no delay the actor moves at once."""
    import torch

    from spotbench.train.builders import build
    from spotbench.train.spec import TrainSpec

    moved = {}
    for delay in (10_000, 0):
        spec = TrainSpec.create(
            "sac",
            "flat-contact",
            0,
            1000,
            horizon=50,
            hyperparams={"learning_starts": 100, "buffer_size": 2000, "actor_delay": delay},
        )
        model, env = build(spec, spec.config, None)
        try:
            actor = [p.detach().clone() for p in model.actor.parameters()]
            critic = [p.detach().clone() for p in model.critic.parameters()]
            alpha = float(model.log_ent_coef.detach())
            model.learn(300)
            moved[delay] = (
                any(not torch.equal(a, b) for a, b in zip(actor, model.actor.parameters())),
                any(not torch.equal(a, b) for a, b in zip(critic, model.critic.parameters())),
                float(model.log_ent_coef.detach()) != alpha,
            )
        finally:
            env.close()
    assert moved[10_000] == (False, True, False)
    assert moved[0] == (True, True, True)


def test_sacs_smoothness_terms_make_the_deterministic_actor_smoother():
    """CAPS (spotbench.train.sac): with the temporal and spatial terms on, the deterministic
    actor's action changes less between consecutive replayed states than without them, from the
    same seed and data; the actor keeps its own learning rate, the critic Table 1's."""
    import torch

    from spotbench.train.builders import build
    from spotbench.train.spec import TrainSpec

    jitter = {}
    for weight in (0.0, 30.0):
        hyper = {
            "learning_starts": 100,
            "buffer_size": 2000,
            "actor_delay": 0,
            "actor_learning_rate": 1e-3,
            "temporal_smoothness": weight,
            "spatial_smoothness": weight,
        }
        spec = TrainSpec.create("sac", "flat-contact", 0, 1000, horizon=50, hyperparams=hyper)
        model, env = build(spec, spec.config, None)
        try:
            model.learn(500)
            assert model.actor.optimizer.param_groups[0]["lr"] == pytest.approx(1e-3)
            assert model.critic.optimizer.param_groups[0]["lr"] == pytest.approx(spec.params.learning_rate)
            data = model.replay_buffer.sample(400, env=model._vec_normalize_env)
            with torch.no_grad():
                change = model._mean_action(data.observations) - model._mean_action(data.next_observations)
            jitter[weight] = float(change.pow(2).sum(1).mean())
        finally:
            env.close()
    assert jitter[30.0] < 0.5 * jitter[0.0]
