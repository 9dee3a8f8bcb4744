"""Process-wide numeric settings for running the networks (training and inference)."""

from __future__ import annotations

from omnivo.errors import ConfigError


def flush_denormals() -> bool:
    """Make CPU kernels treat subnormal floats as zero (FTZ/DAZ); returns whether the CPU supports it.

    Trained weights, activations and gradients drift into the subnormal range, which x86 CPUs handle
    in microcode: a `tiny` normal-estimator training step at 8×128×256 took 3.0 s with the weights of
    step 500 against 0.85 s with flushing (0.75 s at initialisation), so CPU training slowed down
    3.5× after a few minutes.  Results change only below ~1e-38.  Accelerators are not affected.
    The setting is process-wide (it also applies to numpy and other libraries in the process; for
    example hypothesis refuses to generate subnormal floats under it); torch.set_flush_denormal(False)
    switches it off again.
    """
    import torch

    return bool(torch.set_flush_denormal(True))


UINT8_MAX = 255.0
"""Full scale of the 8-bit images the networks read and write: inputs are scaled to [0, 1] by it."""

AUTO_DEVICE = "auto"
"""Device spec for "the accelerator torch finds, else the CPU"."""


def resolve_device(spec: str, where: str, local_rank: int | None = None):
    """``auto`` → the accelerator torch finds (with ``local_rank``: that process's one of them), else
    the CPU; any other string as a torch device.  ConfigError naming ``where`` when it is none."""
    import torch

    if spec == AUTO_DEVICE:
        if not torch.accelerator.is_available():
            return torch.device("cpu")
        kind = torch.accelerator.current_accelerator().type
        if local_rank is None:
            return torch.device(kind)
        return torch.device(kind, local_rank % torch.accelerator.device_count())
    try:
        return torch.device(spec)
    except (RuntimeError, ValueError):
        raise ConfigError(f"{where}: {spec!r} is not a torch device") from None
