"""Loading rate: the platen speed (as its quasi-static number I) times 2^θ."""

from . import Effect, register


def _rate(theta: float, base) -> list[str]:
    if base.loading.platen_speed is not None:
        return [f"loading.platen_speed={base.loading.platen_speed * 2.0**theta!r}"]
    return [f"loading.quasi_static_number={base.loading.quasi_static_number * 2.0**theta!r}"]


register(Effect(
    name="rate",
    summary="platen speed times 2^θ (θ < 0 is slower, closer to the laboratory's quasi-static test)",
    unit="log2 factor",
    probes=(1.0, -1.0),  # the faster probe first: it is the cheaper one
    bounds=(-1.5, 1.5),
    overrides=_rate,
))
