"""Which torch device a run trains on. `auto` means CUDA where a CUDA device exists, else the
CPU; asking for `cuda` where there is none is an error, never a silent fall-back, so a run's
config.json always names the device it really used."""

from __future__ import annotations

from spotbench.errors import UsageError

DEVICES = ("cpu", "cuda", "auto")


def resolve_device(name: str) -> str:
    """'cpu' or 'cuda' for `name` in DEVICES, checked against this machine."""
    import torch

    if name not in DEVICES:
        raise UsageError(f"unknown device {name!r}: choose one of {', '.join(DEVICES)}")
    available = torch.cuda.is_available()
    if name == "cuda" and not available:
        raise UsageError(
            f"--device cuda: no CUDA device on this machine (torch {torch.__version__}); use --device cpu or auto"
        )
    if name == "auto":
        return "cuda" if available else "cpu"
    return name
