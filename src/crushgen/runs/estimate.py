"""What a campaign will cost before it runs: sphere counts per class and the LAMMPS time they imply.

No grain is built: each class's count follows from the polyhedra of the campaign's own seeds and
the packing's estimate (a fixed count, or ``packing.resolution = "radius"``: counts growing as d³).
The time of a crush is the work of its time steps, spheres × steps × the cost of one sphere-step:

* steps = the platen travel to the stop rule / (platen speed × time step), with the speed and the
  time step the deck would use (``CrushConfig.platen_speed``, ``timestep_factor`` × the critical
  step of the smallest sphere) and the travel ``TRAVEL_TO_STOP`` of the platen gap, which grows
  slowly with the bonds' failure strain (``TRAVEL_STRAIN_EXPONENT``) while the platen speed is
  proportional to it, and with pre-existing cracks as the share of bonds the cracks leave
  (``CRACK_TRAVEL_EXPONENT``: a grain with fewer bonds is softer and comes apart over a longer travel);
* with ``loading.post_peak_speedup`` = k the platen speeds up at ``SPEEDUP_AT`` of that travel and stops
  at ``STOP_AFTER_SPEEDUP`` of it (its rules then watch the support), the part after the speed-up
  costing 1/k of its steps;
* with ``loading.intact_speedup`` = k the travel until ``intact_broken`` of the bonds are broken
  (``INTACT_SHARE`` of the travel to the stop) costs 1/k of its steps;
* the cost of a sphere-step is measured on the machine at hand when asked (:func:`measure_cost`:
  a short crush of a small grain, whose LAMMPS loop time is read from its log), else the median
  ``SPHERE_STEP_S`` of stored campaigns; it grows mildly with the sphere count (``COST_GROWTH``).
  The same machine has run the same deck at 0.7 and at 1.7 µs a sphere-step on different days
  (a shared host), so a cost stored once mispredicts by that factor: measure it where the
  campaign runs, just before it starts.

The travel shares are medians of stored campaigns, so the estimate is a guide, not a promise.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..config import load_config
from ..generator.geometry import make_polyhedron
from ..generator.grain import streams
from ..generator.micro import critical_timestep, mass_floor_radius
from ..generator.deck import render
from ..generator.packing import MIN_GRAIN_SPHERES, sphere_count_and_radius
from ..postproc.tables import loop_time
from ..store import RunDir
from .launch import run_lammps

#: LAMMPS seconds per sphere per step of one serial crush, the median of 183 crushes of 134-2,500
#: spheres, most of 400 (1.17-1.58 µs by campaign, one crush per core; a busier machine is slower)
SPHERE_STEP_S = 1.25e-6
#: the cost of a sphere-step grows as (spheres)^COST_GROWTH (memory traffic of larger grains: 0.67 µs
#: at 500 spheres and 0.85 µs at 5,000 in one run of benchmarks/performance.py)
COST_GROWTH = 0.1
#: the probe: a grain of PROBE_SPHERES spheres crushed over PROBE_TRAVEL of its gap (about 1,000-1,200
#: steps of the elastic loading), long enough that LAMMPS's start-up is not in its loop time
PROBE_SPHERES, PROBE_TRAVEL = 400, 0.005
#: the probe's first steps, all bonds intact, cost more than a whole crush's average step: 1.15× (the
#: median over the 22 crushes of a quick campaign, of the cost of their first 1,176 steps over the whole)
PROBE_TO_CRUSH = 1.15
#: platen travel to the default stop rule, as a share of the platen gap: the median of the same
#: crushes (0.14-0.22 by class and resolution), whose bonds failed at a strain of about REFERENCE_STRAIN
TRAVEL_TO_STOP, REFERENCE_STRAIN = 0.17, 0.034
#: the travel grows as (bond failure strain)^TRAVEL_STRAIN_EXPONENT, far more slowly than the strain
#: (the seating of the platens on a few spheres takes a travel the strain does not set): the same
#: 400-sphere 9-12 mm grain travelled 0.077 of the gap to its stop at a failure strain of 0.21 %
#: (Table 2 as published) and 0.142 at 3.4 % (strength × 16.1), 0.22 on the log scale; 8 grains peaked
#: at 0.054 and 0.094 of the gap at 0.21 % and 3.1 % (0.21)
TRAVEL_STRAIN_EXPONENT = 0.22
#: the travel grows as (share of the bonds left by the pre-existing cracks)^-CRACK_TRAVEL_EXPONENT:
#: fitted through the origin on 285 grains crushed with and without cracks, the same seeds otherwise
#: (0.51 ± 0.13; 400-sphere grains at 0.75-0.91 of their bonds, and fixed-radius grains at 0.85-0.96)
CRACK_TRAVEL_EXPONENT = 0.5
#: with the post-peak speed-up: the travel at which the platen speeds up and the travel to its stop, as
#: shares of the travel to the stop at constant speed (medians 0.101 and 0.143 of the gap against 0.157,
#: 400-sphere crushes of the same grains at speed-up 2 and at constant speed)
SPEEDUP_AT, STOP_AFTER_SPEEDUP = 0.64, 0.91
#: the share of the steps (so of the travel at constant speed) run before a given share of the bonds
#: is broken: means over 295 recorded crushes of 336-7,979 spheres (benchmarks/results/approach.md);
#: interpolated between, held beyond the last
INTACT_SHARE = ((0.0, 0.005, 0.01), (0.0, 0.124, 0.166))
#: the contact-free radius shrink of a packing (about 0.94: docs/model.md)
SHRINK = 0.94
#: seconds a crush costs besides LAMMPS's steps: building and rendering the grain, starting LAMMPS,
#: summarising (measured 3.4 s at 150 spheres, 7.4 s at 2,500, plus about 1 s to start and summarise)
OVERHEAD_S, OVERHEAD_PER_SPHERE_S = 4.0, 2.0e-3
#: starting a local Dask cluster and its workers, once per sweep
CLUSTER_START_S = 10.0


@dataclass(frozen=True)
class CrushCost:
    """What one crush costs on a machine: LAMMPS seconds per sphere per time step, measured on a grain
    of ``spheres`` spheres, and the factor on the stored overhead of building, rendering, starting
    LAMMPS and summarising (1 on the machine that overhead was measured on).

    ``source`` says where the figures come from (a probe on this machine, or stored medians), and
    ``steps`` how many time steps the probe ran (0: no probe).
    """

    sphere_step_s: float
    spheres: int
    overhead_scale: float
    source: str
    steps: int = 0

    def sphere_step(self, spheres: float) -> float:
        """The cost of a sphere-step in a grain of ``spheres`` spheres."""
        return self.sphere_step_s * (spheres / self.spheres) ** COST_GROWTH

    def overhead(self, spheres: float) -> float:
        """Seconds a crush of ``spheres`` spheres costs besides LAMMPS's time steps."""
        return self.overhead_scale * (OVERHEAD_S + OVERHEAD_PER_SPHERE_S * spheres)


#: the medians of stored campaigns, for estimates made without a probe
STORED_COST = CrushCost(SPHERE_STEP_S, PROBE_SPHERES, 1.0, "medians of stored campaigns")


def measure_cost(spec, engine=None) -> CrushCost:
    """This machine's cost of a crush now, from a short crush of one of the campaign's grains.

    The grain is the first of ``spec``'s first class, with the campaign's configuration but
    ``PROBE_SPHERES`` spheres and a travel of ``PROBE_TRAVEL`` of the gap; it is rendered and run
    in a temporary directory (nothing is kept) by the same supervised LAMMPS as a crush.  Its loop
    time gives the cost of a sphere-step (over ``PROBE_TO_CRUSH``, for a whole crush's steps); the
    rest of its wall time (building the grain, rendering, starting LAMMPS, summarising) the factor
    on the stored overhead.  It takes a few seconds, and measures the machine as it is at that
    moment: other work running beside it makes every estimate after it too long.

    Raises
    ------
    EngineError
        When LAMMPS is missing or fails (with the log's last lines).
    """
    size = spec.sizes[0]
    cfg = load_config(None, [f'grain.size_class="{size}"', f"seed={spec.grain_seed(size, 0)}", *spec.overrides,
                             'packing.resolution="count"', f"packing.spheres={PROBE_SPHERES}",
                             f"loading.max_travel={PROBE_TRAVEL}", "run.mpi_ranks=1"], base=spec.base_tree())
    start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="crushgen-probe-") as tmp:
        run_dir = render(cfg, tmp)
        result = run_lammps(run_dir, engine)
        seconds, steps = loop_time(RunDir(run_dir).log_text())
    wall = time.monotonic() - start
    spheres = int(result["spheres"])
    return CrushCost(
        sphere_step_s=seconds / (steps * spheres) / PROBE_TO_CRUSH,
        spheres=spheres,
        overhead_scale=(wall - seconds) / STORED_COST.overhead(spheres),
        source=f"measured now: {steps} steps of a {spheres}-sphere grain in {seconds:.2f} s, {wall:.1f} s in all",
        steps=steps,
    )


def crush_seconds(cfg, spheres: float, radius: float, height: float,
                  cost: CrushCost = STORED_COST) -> tuple[float, float]:
    """(steps, LAMMPS seconds) of one crush of ``spheres`` spheres of mean radius ``radius`` in a grain
    ``height`` high (the platen gap), at the configuration's speed and time step and ``cost`` of a
    sphere-step."""
    ld = cfg.loading
    rho = cfg.material.density * ld.density_scale
    r_min = radius * (1.0 - cfg.packing.radius_spread) * SHRINK  # radii are uniform in r(1 ± spread)
    lightest = mass_floor_radius(r_min, radius * SHRINK, ld.mass_floor)
    dt = ld.timestep_factor * critical_timestep(cfg.material, lightest, rho)
    share = (travel_at_loading_speed(ld.post_peak_speedup, ld.intact_speedup, ld.intact_broken)
             * (failure_strain(cfg) / REFERENCE_STRAIN) ** TRAVEL_STRAIN_EXPONENT
             * intact_bond_share(cfg, radius) ** -CRACK_TRAVEL_EXPONENT)
    steps = min(share, ld.max_travel) * height / (cfg.platen_speed() * dt)
    return steps, cost.sphere_step(spheres) * spheres * steps


def failure_strain(cfg) -> float:
    """The strain at which a bond of the reference strength fails: strength_scale × Φ over the
    stiffened modulus stiffness_scale × E* (the quasi-static platen speed follows the same ratio)."""
    return cfg.bonds.reference_strength / (cfg.material.effective_modulus * cfg.material.stiffness_scale)


def intact_bond_share(cfg, radius: float) -> float:
    """The expected share of a grain's bonds that its pre-existing cracks leave, for spheres of mean
    radius ``radius``.

    A segment of length l crosses on average ρ π a² l ⟨|cos θ|⟩ = ρ π a² l / 2 randomly oriented
    discs of radius a at a density ρ; a bond is about 2r long, so none crosses it with probability
    exp(−ρ π a² r).  Discs near the faces reach partly outside the grain, so the generator's grains
    keep a little more (0.01-0.04 more of their bonds at 400 spheres).
    """
    density = cfg.bonds.crack_density(cfg.grain.size_class.value)
    return float(np.exp(-density * np.pi * cfg.bonds.flaw_radius ** 2 * radius))


def travel_at_loading_speed(speedup: float, intact_speedup: float = 1.0, intact_broken: float = 0.0) -> float:
    """The platen travel to the stop rule as a share of the gap, counting the travel after a post-peak
    speed-up of ``speedup`` at 1/speedup, and that of a fast intact phase (until ``intact_broken`` of
    the bonds are broken) at 1/``intact_speedup`` (so that steps = share × gap / (v × dt))."""
    share = 1.0 if speedup <= 1.0 else SPEEDUP_AT + (STOP_AFTER_SPEEDUP - SPEEDUP_AT) / speedup
    if intact_speedup > 1.0:
        share -= float(np.interp(intact_broken, *INTACT_SHARE)) * (1.0 - 1.0 / intact_speedup)
    return TRAVEL_TO_STOP * share


def campaign_estimate(spec, sample: int = 6, workers: int = 2, cost: CrushCost = STORED_COST) -> pd.DataFrame:
    """Per class of ``spec`` (a :class:`~crushgen.runs.sweep.SweepSpec`): mean sphere count, d/R, the
    estimated steps, LAMMPS seconds and whole seconds (with the overhead) per crush, hours for the
    class on ``workers`` workers, at ``cost`` of a sphere-step (see :func:`measure_cost`), and
    ``refused``: the share of the sampled grains that would hold fewer than ``MIN_GRAIN_SPHERES``
    spheres, which the generator refuses (they fail in the sweep and are its smallest grains).  The
    figures per crush are those of the grains that are crushed, and the class's hours count only
    them."""
    base = spec.base_tree()
    rows = []
    for size in spec.sizes:
        counts, d_over_r, steps, seconds = [], [], [], []
        for i in range(min(sample, spec.grains)):
            cfg = load_config(None, [f'grain.size_class="{size}"', f"seed={spec.grain_seed(size, i)}",
                                     *spec.overrides], base=base)
            poly = make_polyhedron(cfg.grain, streams(cfg.seed)["geometry"])
            n, r = sphere_count_and_radius(cfg.packing, poly.volume)
            # the grain rests on a face: its height is about the smallest extent of the polyhedron
            height = float(np.ptp(poly.vertices, axis=0).min())
            k, s = crush_seconds(cfg, n, r, height, cost)
            counts.append(n)
            d_over_r.append(poly.sieve_size / r)
            steps.append(k)
            seconds.append(s)
        # a refused grain fails at once in the sweep: it costs no crush, so the figures are the rest's
        # (every grain's when all are refused: shown, though nothing will be crushed)
        kept = np.array(counts) >= MIN_GRAIN_SPHERES
        refused = 1.0 - float(np.mean(kept))
        crushed = kept if kept.any() else np.ones_like(kept)
        mean = lambda values: float(np.mean(np.asarray(values)[crushed]))  # noqa: E731
        lammps, spheres = mean(seconds), mean(counts)
        per_crush = lammps + cost.overhead(spheres)
        rows.append({"size_class": size, "spheres": round(spheres),
                     "d_over_R": round(mean(d_over_r), 1), "steps": round(mean(steps), -2),
                     "lammps_s": round(lammps, 1), "crush_s": round(per_crush, 1),
                     "class_h": round(per_crush * spec.grains * (1.0 - refused) / workers / 3600.0, 3),
                     "refused": round(refused, 2)})
    return pd.DataFrame(rows)


def queued_grain_seconds(table: pd.DataFrame) -> dict[str, float]:
    """Expected seconds of one queued grain per class of a :func:`campaign_estimate` table: a crush's,
    weighted by the share that is crushed (a grain the generator refuses fails at once)."""
    return {row.size_class: row.crush_s * (1.0 - row.refused) for row in table.itertuples()}


def remaining_seconds(crush_s: dict[str, float], queued: dict[str, int], finished: dict[str, int],
                      elapsed: float, workers: int) -> float:
    """Wall seconds a running sweep still needs, from the estimated seconds of one crush per class
    (``crush_s``), the crushes queued and finished per class, the seconds elapsed and the workers.

    Before ``workers`` crushes have finished it is the estimate less the time elapsed; after, the
    estimated work left is scaled by how the work done so far compares with its estimate, so a class
    of large grains counts for what it costs, not as one crush among others (a count-based ETA is
    wrong by the classes' cost ratio, 17× in the spheres of a fixed-radius campaign).
    """
    planned = sum(crush_s[c] * n for c, n in queued.items()) / workers
    done = sum(crush_s[c] * n for c, n in finished.items()) / workers
    if sum(finished.values()) < workers or done <= 0:
        return max(planned - elapsed, 0.0)
    return max(planned - done, 0.0) * elapsed / done
