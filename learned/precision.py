"""Training precision: fp32, or bf16 autocast where the hardware computes bf16 natively.

bf16 autocast runs the convolutions and matrix products in bfloat16 while the
loss, the gradients' accumulation into the weights and Adam's state stay in
fp32.  It pays only where the chip has bf16 arithmetic (AMX-BF16 or
AVX512-BF16 on x86 CPUs, any recent CUDA GPU); elsewhere torch emulates it
and an epoch gets slower, not faster, so ``auto`` picks fp32 there.
"""

from __future__ import annotations

import contextlib

import torch

PRECISIONS = ("auto", "fp32", "bf16")


class PrecisionError(ValueError):
    """A precision that is unknown or that this device cannot run."""


def native_bf16(device: torch.device) -> bool:
    """Whether ``device`` computes bf16 in hardware (so autocast is a speed-up there)."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    if device.type == "cpu":
        capabilities = torch.cpu.get_capabilities()
        return bool(capabilities.get("amx_bf16") or capabilities.get("avx512_bf16"))
    return False


def resolve_precision(name: str, device: torch.device) -> str:
    """``fp32`` or ``bf16`` for a requested ``auto|fp32|bf16`` on ``device``."""
    if name not in PRECISIONS:
        raise PrecisionError(f"unknown precision {name!r}; choose one of {', '.join(PRECISIONS)}")
    if name == "auto":
        return "bf16" if native_bf16(device) else "fp32"
    if name == "bf16" and device.type not in ("cpu", "cuda"):
        raise PrecisionError(f"bf16 autocast is available on cpu and cuda devices, not on {device.type}")
    return name


def autocast(precision: str, device: torch.device) -> contextlib.AbstractContextManager:
    """The context a forward pass runs in: bf16 autocast, or nothing for fp32."""
    if precision == "bf16":
        return torch.autocast(device.type, dtype=torch.bfloat16)
    return contextlib.nullcontext()
