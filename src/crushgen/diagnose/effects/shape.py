"""Grain shape: more (θ > 0) or less (θ < 0) elongated and flat than the baseline."""

from . import Effect, register


def _shape(theta: float, base) -> list[str]:
    e = min(1.0, base.grain.elongation * (1.0 - theta))
    f = min(1.0, base.grain.flatness * (1.0 - theta))
    return [f"grain.elongation={e!r}", f"grain.flatness={f!r}"]


register(Effect(
    name="shape",
    summary="Zingg ratios b/a and c/b times (1 - θ)",
    unit="relative change",
    probes=(0.25, -0.25),
    bounds=(-0.3, 0.3),
    overrides=_shape,
))
