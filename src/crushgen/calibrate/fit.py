"""Fit micro-parameters so that a simulated campaign matches a target's statistics.

Method
------
* Common random numbers: every candidate parameter set crushes the *same*
  grains (same campaign seed, so the same shapes, packings and uniform draws
  U of the bond strengths); only the parameters change, so the objective is a
  smooth function of them rather than a noisy one.
* Parameters are fitted in log space (they are positive scale factors) by a
  damped Gauss-Newton iteration on standardised residuals
  r = (statistic_sim - statistic_target) / se, with statistics ln σ0 and m of
  each fitted class (m only when a parameter that controls it, such as
  the bond Weibull shape, is fitted; and the mean of ln travel at the peak when the target has
  it, which pins the stiffness: the statistic the diagnosis compares). The Jacobian comes from forward differences
  of a local linear regression over the evaluations nearest the current best
  point (first design: one log-step ``h`` = 0.3 along each parameter; wide
  steps and a regression average over the bond-by-bond chaos of single
  crushes); a trust radius halves when a step does not lower chi2. Each campaign is cached in its own
  sweep directory, so an interrupted calibration resumes.
* Uncertainty: se combines the target's and the simulation's sampling error
  (asymptotic Weibull MLE variances, see :mod:`.targets`); the covariance of
  the fitted log-parameters is (JᵀJ)⁻¹, so each parameter's 95 % interval
  says how well the target's statistics and the finite number of simulated
  grains determine it.
* Held-out classes are then crushed with the fitted parameters and compared
  with the target: the size effect is a prediction, not part of the fit.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd

from ..config import ConfigError, load_config
from ..units import parse_number
from ..runs.sweep import SweepSpec, run_sweep
from ..store import Sweep
from .targets import ClassStats, Target, class_stats

#: calibratable parameters: name -> (configuration key, lower bound, upper bound)
PARAMETERS: dict[str, tuple[str, float, float]] = {
    "strength_scale": ("bonds.strength_scale", 1e-3, 1e4),
    "stiffness_scale": ("material.stiffness_scale", 1e-3, 1e4),
    "cohesion_ratio": ("bonds.cohesion_ratio", 0.05, 10.0),
    "radius_multiplier": ("bonds.radius_multiplier", 0.05, 1.0),
    "weibull_shape": ("bonds.weibull_shape", 0.3, 50.0),
    # strength and stiffness scaled together, so the bonds fail at Table 2's strain Φ/E* whatever the
    # strength (the strength alone, at Table 2's E*, makes them fail at strength_scale × that strain)
    "strength_stiffness_scale": ("bonds.strength_scale", 1e-3, 1e4),
}
#: further configuration keys a parameter sets to its value
TIED: dict[str, tuple[str, ...]] = {"strength_stiffness_scale": ("material.stiffness_scale",)}


def parameter_keys(name: str) -> tuple[str, ...]:
    """Every configuration key the calibrated parameter ``name`` sets."""
    return (PARAMETERS[name][0], *TIED.get(name, ()))


def check_parameters(names: list[str]) -> None:
    bad = [n for n in names if n not in PARAMETERS]
    if bad or not names:
        raise ConfigError(
            f"--params: unknown parameter(s) {', '.join(bad) or '(none given)'}; valid: {', '.join(PARAMETERS)}"
        )
    keys = [k for n in names for k in parameter_keys(n)]
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        users = [n for n in names if set(parameter_keys(n)) & set(twice)]
        raise ConfigError(f"--params: {', '.join(users)} all set {', '.join(twice)}; fit one of them")


def start_values(items: list[str], params: list[str]) -> dict[str, float]:
    """``["strength_scale=14.542"]`` as the fit's starting point (default: the base configuration's values).

    Raises
    ------
    ConfigError
        Naming an item that is not ``name=value``, a name not among ``params``, or a value that is not
        a number inside the parameter's range.
    """
    check_parameters(params)
    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or name not in params:
            raise ConfigError(f"--start {item!r}: expected NAME=VALUE with NAME one of the fitted parameters "
                              f"({', '.join(params)})")
        try:
            value = float(parse_number(text.strip()))
        except ValueError as exc:
            raise ConfigError(f"--start {name}: {exc}") from None
        lo, hi = PARAMETERS[name][1:]
        if not lo <= value <= hi:
            raise ConfigError(f"--start {name} = {value:g}: valid range {lo:g}-{hi:g}")
        out[name] = value
    return out


@dataclass
class Evaluation:
    values: dict[str, float]
    stats: dict[str, dict[str, float]]
    chi2: float
    crushes: int
    sweep_dir: str
    #: LAMMPS wall time summed over the campaign's crushes (what the candidate cost, cached or not)
    crush_seconds: float = 0.0


@dataclass
class CalibrationResult:
    target: str
    fit_classes: list[str]
    params: dict[str, dict[str, Any]]  # value, sd_log, ci95
    chi2: float
    dof: int
    evaluations: list[Evaluation] = field(default_factory=list)
    crushes: int = 0
    wall_time: float = 0.0
    grains: int = 0
    seed: int = 0
    base_overrides: list[str] = field(default_factory=list)
    predictions: list[dict[str, Any]] = field(default_factory=list)
    #: the sphere resolution every campaign was crushed at (packing.resolution and its size)
    resolution: dict[str, Any] = field(default_factory=dict)

    def values(self) -> dict[str, float]:
        return {k: v["value"] for k, v in self.params.items()}

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, default=float)


class Calibration:
    """A calibration problem: target, classes, parameters and the campaign that evaluates a candidate."""

    def __init__(
        self,
        target: Target,
        root: str | Path,
        params: list[str],
        grains: int = 8,
        seed: int = 1,
        base_overrides: list[str] | None = None,
        config_file: str | None = None,
        profile: str | None = None,
        workers: int = 2,
        log_step: float = 0.3,
        fit_m: bool | None = None,
        on_event: Callable[[str], None] | None = None,
        cluster: dict | None = None,
    ) -> None:
        check_parameters(params)
        self.target = target
        self.root = Path(root)
        self.params = params
        self.grains = grains
        self.seed = seed
        self.base = list(base_overrides or [])
        self.config_file = config_file
        self.profile = profile
        self.workers = workers
        # where the candidates' campaigns run: run_sweep's ``scheduler`` and ``slurm`` (default: local)
        self.cluster = dict(cluster or {})
        self.h = log_step
        # m is matched only when a parameter that controls it is fitted: the scale factors do not,
        # and an m estimated from a handful of grains would only add noise to their fit
        self.fit_m = "weibull_shape" in params if fit_m is None else fit_m
        self.say = on_event or (lambda msg: None)
        self.cache: dict[str, Evaluation] = {}
        self.weights: dict[tuple[str, str], float] | None = None
        base_cfg = load_config(config_file, self.base, profile=profile)  # refuses a bad base before anything runs
        self.start = {p: _get(base_cfg, PARAMETERS[p][0]) for p in params}
        pk = base_cfg.packing
        self.resolution = ({"mode": pk.resolution.value, "spheres": pk.spheres} if pk.resolution.value == "count"
                           else {"mode": pk.resolution.value, "sphere_radius_m": pk.sphere_radius})
        if pk.resolution.value == "count" and pk.volume_exponent:
            self.resolution.update(volume_exponent=pk.volume_exponent, reference_size_m=pk.reference_size)

    # -- one candidate = one cached campaign ----------------------------------------
    def _overrides(self, values: dict[str, float]) -> list[str]:
        return [*self.base, *(f"{key}={values[p]:.5g}" for p in self.params for key in parameter_keys(p))]

    def campaign(self, sizes: list[str], values: dict[str, float]) -> pd.DataFrame:
        overrides = self._overrides(values)
        tag = hashlib.sha256(json.dumps([sizes, overrides, self.grains, self.seed]).encode()).hexdigest()[:12]
        spec = SweepSpec.with_profile(self.profile, sizes=sizes, grains=self.grains, seed=self.seed,
                                      overrides=overrides, config_file=self.config_file)
        sweep_dir = self.root / "campaigns" / tag
        run_sweep(sweep_dir, spec, workers=self.workers, **self.cluster)
        table = Sweep(sweep_dir).strength_results()[0]  # a grain that was not crushed has no strength
        table.attrs["sweep_dir"] = str(sweep_dir)
        return table

    def evaluate(self, log_values: np.ndarray) -> Evaluation:
        values = {p: float(f"{math.exp(x):.5g}") for p, x in zip(self.params, log_values)}
        key = json.dumps(values, sort_keys=True)
        if key in self.cache:
            return self.cache[key]
        sizes = list(self.target.classes)
        table = self.campaign(sizes, values)
        stats = {}
        for size in sizes:
            sub = table[table["size_class"] == size]
            if len(sub) < 3:
                raise RuntimeError(f"class {size}: only {len(sub)} crushes finished at {values}; see {table.attrs['sweep_dir']}")
            stats[size] = asdict(class_stats(sub["sigma"].to_numpy(), sub["travel_at_peak"].to_numpy()))
        if self.weights is None:
            self.weights = self._weights(stats)
        seconds = float(table["wall_time"].sum()) if "wall_time" in table else 0.0
        ev = Evaluation(values, stats, float(np.sum(self.residuals_of(stats) ** 2)), len(table), table.attrs["sweep_dir"],
                        seconds)
        self.cache[key] = ev
        self.say(f"{values}: chi2 {ev.chi2:.3g}  " + "  ".join(
            f"{s}: σ0 {v['sigma0'] / 1e6:.2f} MPa m {v['m']:.2f}" for s, v in stats.items()))
        return ev

    # -- residuals ------------------------------------------------------------------------
    def _statistics(self) -> list[tuple[str, str]]:
        out = []
        for size, t in self.target.classes.items():
            out.append((size, "ln_sigma0"))
            if self.fit_m:
                out.append((size, "m"))
            if t.se_ln_travel() is not None:
                out.append((size, "ln_travel"))
        return out

    def _weights(self, sim: dict[str, dict]) -> dict[tuple[str, str], float]:
        """se of each statistic: target and simulation sampling errors combined (fixed at the start)."""
        w = {}
        for size, stat in self._statistics():
            t, s = self.target.classes[size], ClassStats(**sim[size])
            if stat == "ln_sigma0":
                w[(size, stat)] = math.hypot(t.se_ln_sigma0(), s.se_ln_sigma0())
            elif stat == "m":
                w[(size, stat)] = math.hypot(t.se_m(), s.se_m())
            else:
                w[(size, stat)] = math.hypot(t.se_ln_travel(), s.se_ln_travel() or 0.0)
        return w

    def residuals_of(self, sim: dict[str, dict]) -> np.ndarray:
        r = []
        for size, stat in self._statistics():
            t, s = self.target.classes[size], sim[size]
            if stat == "ln_sigma0":
                d = math.log(s["sigma0"] / t.sigma0)
            elif stat == "m":
                d = s["m"] - t.m
            else:
                d = s["ln_travel"] - t.ln_travel
            r.append(d / self.weights[(size, stat)])
        return np.array(r)

    def residuals(self, log_values: np.ndarray) -> np.ndarray:
        return self.residuals_of(self.evaluate(log_values).stats)

    # -- the fit --------------------------------------------------------------------------
    def _local_jacobian(self, xs: list[np.ndarray], rs: list[np.ndarray], centre: np.ndarray) -> np.ndarray:
        """Slope of the residuals from a linear regression over the evaluations nearest ``centre``.

        A regression over several points, rather than one forward difference,
        averages out the bond-by-bond chaos that makes single crushes jump.
        """
        p = len(centre)
        order = np.argsort([np.linalg.norm(x - centre) for x in xs])[: max(2 * p + 1, p + 1)]
        X = np.column_stack([np.ones(len(order)), np.array([xs[i] - centre for i in order])])
        R = np.array([rs[i] for i in order])
        coef, *_ = np.linalg.lstsq(X, R, rcond=None)
        return coef[1:].T  # (statistics, parameters)

    def fit(self, max_evals: int = 10, tol: float = 0.03, initial: dict[str, float] | None = None) -> CalibrationResult:
        """Trust-region Gauss-Newton on a local linear response surface, in log-parameters."""
        t0 = time.monotonic()
        start = {**self.start, **(initial or {})}
        x = np.log([start[p] for p in self.params])
        lo = np.log([PARAMETERS[p][1] for p in self.params])
        hi = np.log([PARAMETERS[p][2] for p in self.params])
        xs = [x.copy()]
        rs = [self.residuals(x)]
        for j in range(len(x)):  # initial design: one step of h along each parameter
            xj = x.copy()
            xj[j] += self.h
            xs.append(xj)
            rs.append(self.residuals(xj))
        best = int(np.argmin([r @ r for r in rs]))
        radius = 1.5  # at most a factor 4.5 per step
        while len(xs) < max_evals:
            J = self._local_jacobian(xs, rs, xs[best])
            step, *_ = np.linalg.lstsq(J, -rs[best], rcond=None)
            norm = np.linalg.norm(step)
            if norm > radius:
                step *= radius / norm
            x_new = np.clip(xs[best] + step, lo, hi)
            if np.max(np.abs(x_new - xs[best])) < tol:
                break
            xs.append(x_new)
            rs.append(self.residuals(x_new))
            if rs[-1] @ rs[-1] < rs[best] @ rs[best]:
                best = len(xs) - 1
                radius = min(2 * radius, 3.0)
            else:
                radius /= 2
        x, r = xs[best], rs[best]
        J = self._local_jacobian(xs, rs, x)
        cov = np.linalg.pinv(J.T @ J)
        sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        params = {
            p: {
                "value": float(f"{math.exp(x[j]):.5g}"),
                "sd_log": float(sd[j]),
                "ci95": [float(math.exp(x[j] - 1.96 * sd[j])), float(math.exp(x[j] + 1.96 * sd[j]))],
                "key": PARAMETERS[p][0],
                "tied_keys": list(TIED.get(p, ())),
            }
            for j, p in enumerate(self.params)
        }
        evals = list(self.cache.values())
        return CalibrationResult(
            target=self.target.name,
            fit_classes=list(self.target.classes),
            params=params,
            chi2=float(r @ r),
            dof=len(r) - len(x),
            evaluations=evals,
            crushes=sum(e.crushes for e in evals),
            wall_time=time.monotonic() - t0,
            grains=self.grains,
            seed=self.seed,
            base_overrides=self.base,
            resolution=self.resolution,
        )

    def predict(self, result: CalibrationResult, target: Target, sizes: list[str]) -> list[dict[str, Any]]:
        """Crush held-out classes with the fitted parameters; compare with the target's σ0 and m."""
        from ..analysis.weibull import class_table

        if not sizes:
            return []
        table = self.campaign(sizes, result.values())
        fits = class_table(table, n_boot=1000, seed=self.seed).set_index("size_class")
        out = []
        for size in sizes:
            row = fits.loc[size]
            t = target.classes.get(size)
            entry = {
                "size_class": size,
                "n_sim": int(row["n"]),
                "sigma0_sim_mpa": float(row["sigma0_mle_mpa"]),
                "sigma0_sim_ci": [float(row["sigma0_mle_lo_mpa"]), float(row["sigma0_mle_hi_mpa"])],
                "m_sim": float(row["m_mle"]),
                "m_sim_ci": [float(row["m_mle_lo"]), float(row["m_mle_hi"])],
                "sweep_dir": table.attrs["sweep_dir"],
            }
            if t is not None:
                sim = ClassStats(n=int(row["n"]), sigma0=entry["sigma0_sim_mpa"] * 1e6, m=entry["m_sim"])
                se = math.hypot(t.se_ln_sigma0(), sim.se_ln_sigma0())
                entry.update(
                    sigma0_target_mpa=t.sigma0 / 1e6,
                    m_target=t.m,
                    z_sigma0=math.log(sim.sigma0 / t.sigma0) / se,
                    z_m=(sim.m - t.m) / math.hypot(t.se_m(), sim.se_m()),
                )
            out.append(entry)
        result.predictions = out
        return out


def _get(cfg, dotted: str) -> float:
    node: Any = cfg
    for k in dotted.split("."):
        node = getattr(node, k)
    return float(node)
