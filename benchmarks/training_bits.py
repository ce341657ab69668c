"""Which library's CPU dispatch changes the bits of a float32 training step? The environment is the
same to the bit on every x86 CPU (benchmarks/cpu_agreement.py); training is not, and this script
finds which of PyTorch's libraries decides that on the machine it runs on.

Each switch below runs in a fresh process (they are read when the libraries load) the same seeded,
single-threaded float32 work, and every result is compared bit for bit with the one this CPU's
defaults give:

- products: torch.mm and F.linear at the shapes the study's networks use (MKL's sgemm, or ATen's
  own kernel where PyTorch does not call BLAS);
- reductions: sum, mean and std (ATen's vectorized kernels, picked by ATEN_CPU_CAPABILITY);
- elementwise: tanh, exp, sigmoid (ATen's vectorized kernels);
- mlp: 30 Adam steps of a 16-256-256-14 tanh network on fixed data (SB3's PPO network);
- ppo, ars: a few SB3 PPO and sb3-contrib ARS updates on the SpotMicro environment itself
  (flat-contact, 100-step episodes, Table 1's networks; the parameters after training).

The switches: ATen's capability (ATEN_CPU_CAPABILITY), MKL's instruction set
(MKL_ENABLE_INSTRUCTIONS) and its reproducible branches (MKL_CBWR), oneDNN's instruction set
(ONEDNN_MAX_CPU_ISA), oneDNN off (torch.backends.mkldnn.enabled = False), and MKL_DEBUG_CPU_TYPE=5
(the old switch that made MKL treat an AMD CPU as Intel; ignored by MKL since 2020.1). The
defaults run twice: the second is the control that the work is deterministic at all. Then the
code path each library says it took: MKL's own verbose line (the branch it dispatched to) and
oneDNN's (its ISA, and whether any oneDNN primitive ran in float32 work at all).

    python benchmarks/training_bits.py              # every switch, kernels and training (minutes)
    python benchmarks/training_bits.py --kernels    # the kernel-level work only (seconds a switch)
    python benchmarks/training_bits.py --smoke      # two switches, kernels only: that it runs
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

SWITCHES: dict[str, dict[str, str]] = {
    "defaults": {},
    "defaults, again (control)": {},
    "ATEN_CPU_CAPABILITY=default": {"ATEN_CPU_CAPABILITY": "default"},
    "ATEN_CPU_CAPABILITY=avx2": {"ATEN_CPU_CAPABILITY": "avx2"},
    "ATEN_CPU_CAPABILITY=avx512": {"ATEN_CPU_CAPABILITY": "avx512"},
    "MKL_ENABLE_INSTRUCTIONS=SSE4_2": {"MKL_ENABLE_INSTRUCTIONS": "SSE4_2"},
    "MKL_ENABLE_INSTRUCTIONS=AVX2": {"MKL_ENABLE_INSTRUCTIONS": "AVX2"},
    "MKL_ENABLE_INSTRUCTIONS=AVX512": {"MKL_ENABLE_INSTRUCTIONS": "AVX512"},
    "MKL_CBWR=COMPATIBLE": {"MKL_CBWR": "COMPATIBLE"},
    "MKL_CBWR=AUTO": {"MKL_CBWR": "AUTO"},
    "MKL_CBWR=AVX2": {"MKL_CBWR": "AVX2"},
    "MKL_CBWR=AVX512": {"MKL_CBWR": "AVX512"},
    "MKL_DEBUG_CPU_TYPE=5": {"MKL_DEBUG_CPU_TYPE": "5"},
    "ONEDNN_MAX_CPU_ISA=AVX2": {"ONEDNN_MAX_CPU_ISA": "AVX2"},
    "mkldnn off": {"SPOTBENCH_PROBE_NO_MKLDNN": "1"},
    "Intel box's AVX2 triple": {
        "MKL_ENABLE_INSTRUCTIONS": "AVX2",
        "ONEDNN_MAX_CPU_ISA": "AVX2",
        "ATEN_CPU_CAPABILITY": "avx2",
    },
}
"""Name -> the environment a probe runs under. "Intel box's AVX2 triple" is what the Intel Xeon ran
the quick study under (docs/reproducibility.md): ARS flat-contact 86.5 there, against 87.3 without."""
SMOKE_SWITCHES = ("defaults", "ATEN_CPU_CAPABILITY=default")
INSPECT = ("defaults", "MKL_ENABLE_INSTRUCTIONS=AVX512", "MKL_CBWR=COMPATIBLE", "MKL_CBWR=AVX512")
"""The switches whose code paths the libraries are asked to name (their verbose output)."""
KERNELS = ("products", "reductions", "elementwise", "mlp")
TRAINING = ("ppo", "ars")
SHAPES = ((1, 16, 14), (256, 16, 256), (256, 256, 256), (256, 256, 14), (2048, 16, 64))
"""(m, k, n) of the products: ARS's linear policy on one observation, and the layers of a 2x256
network on a 256-sample minibatch and on a 2048-step rollout."""


def _kernels(torch: Any) -> dict[str, list[np.ndarray]]:
    import torch.nn.functional as F

    rng = np.random.default_rng(0)

    def randn(*shape: int) -> Any:
        """Uniform in [-1, 1): numpy's random() is integer arithmetic and one exact scaling, the
        same on every CPU (torch.randn and numpy's normals go through vectorized or libm
        transcendentals, which could differ between the machines compared)."""
        return torch.from_numpy((rng.random(shape) * 2.0 - 1.0).astype(np.float32))

    out: dict[str, list[Any]] = {"products": [], "reductions": [], "elementwise": [], "mlp": []}
    for m, k, n in SHAPES:
        a, b, bias = randn(m, k), randn(k, n), randn(n)
        out["products"] += [torch.mm(a, b), F.linear(a, b.T.contiguous(), bias)]
    x, y, big = randn(4099), randn(4099), randn(256, 256)
    out["reductions"] += [x.sum(), x.mean(), x.std(), (x * y).sum(), big.sum(dim=0), big.sum(dim=1)]
    out["elementwise"] += [torch.tanh(x), torch.exp(x), torch.sigmoid(x)]
    net = torch.nn.Sequential(
        torch.nn.Linear(16, 256), torch.nn.Tanh(), torch.nn.Linear(256, 256), torch.nn.Tanh(), torch.nn.Linear(256, 14)
    )
    with torch.no_grad():
        for p in net.parameters():
            p.copy_(randn(*p.shape) * 0.1)
    opt = torch.optim.Adam(net.parameters(), lr=3e-4)
    inputs, targets = randn(256, 16), randn(256, 14)
    for _ in range(30):
        opt.zero_grad()
        loss = F.mse_loss(net(inputs), targets)
        loss.backward()
        opt.step()
    out["mlp"] += list(net.parameters())
    return {name: [t.detach().numpy().copy() for t in tensors] for name, tensors in out.items()}


def _training(torch: Any) -> dict[str, list[np.ndarray]]:
    from sb3_contrib import ARS
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from spotbench.envs.config import env_config_for
    from spotbench.envs.spot_env import SpotMicroEnv

    def env() -> VecNormalize:
        return VecNormalize(DummyVecEnv([lambda: SpotMicroEnv(config=env_config_for("flat-contact", horizon=100))]))

    out: dict[str, list[np.ndarray]] = {}
    ppo_env = env()
    ppo = PPO(
        "MlpPolicy",
        ppo_env,
        n_steps=256,
        batch_size=64,
        n_epochs=4,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": {"pi": [256, 256], "vf": [256, 256]}},
    )
    ppo.learn(768)
    out["ppo"] = [p.detach().numpy().copy() for p in ppo.policy.parameters()]
    ppo_env.close()
    ars_env = env()
    ars = ARS("LinearPolicy", ars_env, n_delta=4, n_top=2, learning_rate=0.02, delta_std=0.02, seed=0, device="cpu")
    ars.learn(2400)
    out["ars"] = [p.detach().numpy().copy() for p in ars.policy.parameters()]
    ars_env.close()
    return out


def probe(save: Path, training: bool) -> dict[str, Any]:
    """In this process, under the environment it was started with: every result saved to `save`;
    returns their hashes and what torch says of this CPU."""
    import torch

    torch.set_num_threads(1)
    if os.environ.get("SPOTBENCH_PROBE_NO_MKLDNN"):
        torch.backends.mkldnn.enabled = False  # type: ignore[assignment]
    results = _kernels(torch) | (_training(torch) if training else {})
    flat = {f"{name}/{i}": a for name, arrays in results.items() for i, a in enumerate(arrays)}
    np.savez(save, **flat)  # type: ignore[arg-type]
    digest = {
        name: hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes() for a in arrays)).hexdigest()[:12]
        for name, arrays in results.items()
    }
    return {"hash": digest, "capability": torch.backends.cpu.get_cpu_capability()}


def inspect() -> dict[str, Any]:
    """The kernel-level work once more, with MKL's and oneDNN's verbose output on (it goes to
    stdout, where the parent reads it)."""
    import torch

    torch.set_num_threads(1)
    with torch.backends.mkl.verbose(torch.backends.mkl.VERBOSE_ON):
        _kernels(torch)
    return {}


def _child(name: str, mode: str, save: Path, training: bool) -> tuple[dict[str, Any], list[str]]:
    extra = SWITCHES[name] | ({"ONEDNN_VERBOSE": "1"} if mode == "inspect" else {})
    command = [sys.executable, __file__, f"--{mode}", str(save)] + (["--training"] if training else [])
    done = subprocess.run(command, env=os.environ | extra, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"training_bits.py: the probe under {name} failed:\n{done.stderr[-3000:]}")
    lines = done.stdout.splitlines()
    result = json.loads(next(line for line in reversed(lines) if line.startswith("{")))
    return result, lines


def _differs(a: np.lib.npyio.NpzFile, b: np.lib.npyio.NpzFile, name: str) -> str:
    """'same' or 'N of M values, max relative difference R' for one piece of work."""
    keys = sorted((k for k in a.files if k.split("/")[0] == name), key=lambda k: int(k.split("/")[1]))
    x = np.concatenate([a[k].ravel() for k in keys]).astype(np.float64)
    y = np.concatenate([b[k].ravel() for k in keys]).astype(np.float64)
    changed = x != y
    if not changed.any():
        return "same"
    rel = np.abs(x - y)[changed] / np.maximum(np.abs(x[changed]), 1e-30)
    return f"{int(changed.sum())} of {x.size}, max rel {rel.max():.1e}"


def _code_paths(lines: list[str]) -> dict[str, Any]:
    mkl = [line for line in lines if line.startswith("MKL_VERBOSE")]
    onednn = [line for line in lines if line.startswith("onednn_verbose")]
    version = next((line for line in mkl if "Product build" in line or "architecture" in line), "")
    calls = sorted({line.split()[1].split("(")[0] for line in mkl if "(" in line.split()[1]})
    isa = next((line.split("isa:", 1)[1] for line in onednn if "isa:" in line), "")
    executed = sum(",exec," in line for line in onednn)
    return {
        "mkl": version.removeprefix("MKL_VERBOSE ").strip(),
        "mkl calls": calls,
        "onednn isa": isa,
        "onednn exec": executed,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kernels", action="store_true", help="the kernel-level work only")
    parser.add_argument("--smoke", action="store_true", help="two switches, kernels only: that it runs")
    parser.add_argument("--probe", type=Path, help=argparse.SUPPRESS)  # the child's part
    parser.add_argument("--inspect", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--training", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.probe:
        print(json.dumps(probe(args.probe, args.training)))
        return
    if args.inspect:
        print(json.dumps(inspect()), flush=True)
        return
    import torch

    from spotbench.machine import cpu_record, describe

    training = not (args.kernels or args.smoke)
    names = SMOKE_SWITCHES if args.smoke else tuple(SWITCHES)
    work = KERNELS + (TRAINING if training else ())
    blas = next((s.strip() for s in torch.__config__.show().splitlines() if "Math Kernel Library" in s), "no MKL")
    print(f"{describe(cpu_record())}; torch {torch.__version__}, {blas}")  # the model, its vendor, its flags
    print(f"torch CPU capability: {torch.backends.cpu.get_cpu_capability()}; one thread per process\n")
    with tempfile.TemporaryDirectory() as tmp:
        rows: dict[str, tuple[dict[str, Any], Path]] = {}
        for i, name in enumerate(names):
            save = Path(tmp) / f"{i}.npz"
            result, _ = _child(name, "probe", save, training)
            rows[name] = (result, save)
            print(f"  ran {name} (capability {result['capability']})", flush=True)
        reference = np.load(rows["defaults"][1])
        print(f"\nbits against this CPU's defaults ({', '.join(work)}):")
        print(f"{'switch':34} " + " ".join(f"{w:>34}" for w in work))
        for name, (_, save) in rows.items():
            other = np.load(save)
            print(f"{name:34} " + " ".join(f"{_differs(reference, other, w):>34}" for w in work))
        print("\nhashes of the results:")
        for name, (result, _) in rows.items():
            print(f"{name:34} " + " ".join(f"{result['hash'][w]:>12}" for w in work))
        print("\nthe code paths the libraries name (MKL_VERBOSE, ONEDNN_VERBOSE), on the kernel-level work:")
        for name in INSPECT[:1] if args.smoke else INSPECT:
            paths = _code_paths(_child(name, "inspect", Path(tmp) / "unused", False)[1])
            print(f"{name}:\n  MKL: {paths['mkl'] or 'no MKL call'}; calls {', '.join(paths['mkl calls']) or 'none'}")
            print(
                f"  oneDNN: {paths['onednn exec']} primitives executed; ISA {paths['onednn isa'] or '(not reported)'}"
            )


if __name__ == "__main__":
    main()
