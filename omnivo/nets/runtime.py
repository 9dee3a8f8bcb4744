"""Process-wide numeric settings for running the networks (training and inference)."""

from __future__ import annotations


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
