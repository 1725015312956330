"""Failure mode of one crush (the study's Fig. 9), from its force-displacement curve and its fragments.

The study tells three modes apart:

* Mode I, brittle: edges and corners break first (small early peaks), then a
  main crack and a **sharp** drop; two fragments of similar size.
* Mode II, quasi-brittle: slight fluctuations and microcracks, then a
  **large** drop as the main crack runs; several fragments.
* Mode III, ductile: grinding with small drops, the force **rising while it
  fluctuates**; many fragments.

Three indicators each vote for a mode (thresholds in :class:`ModeCriteria`):

1. post-peak drop (:func:`drop_vote`): the share of the peak force lost
   within a short travel after the peak: ≥ ``sharp_drop`` → I,
   ≥ ``large_drop`` → II, less → III;
2. pre-peak fluctuation (:func:`fluctuation_vote`): the number of
   significant force drops in the upper part of the loading (the running
   maximum above ``early_fraction`` of the peak; early drops are the edge and
   corner chipping every mode may show): ≥ ``many_drops`` → III,
   ≥ ``few_drops`` → II, fewer → I;
3. fragments (:func:`fragment_vote`): two similar pieces holding most of the
   mass → I; fewer than two fragments, more than ``max_several`` fragments, or
   one piece still holding ``grind_largest`` of the mass → III; else II.

The mode is the median of the votes, with the modes ordered I < II < III
(brittle to ductile). With three votes the median always exists, so two
agreeing indicators win and a split I/II/III gives II. An indicator that
cannot be computed (NaN, missing key) does not vote; with two votes that
disagree, and with no vote at all, the answer is II, the intermediate mode.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..errors import DataError, MissingData
from ..store import FAILURE_MODE, LOAD_CELL, RunDir, as_run
from ..postproc.crush import force_displacement
from ..postproc.fragments import MIN_MASS, MIN_SPHERES, fragment_summary, fragments_at

MODES = ("I", "II", "III")


@dataclass(frozen=True)
class ModeCriteria:
    """Thresholds of the failure-mode classification (change them with ``dataclasses.replace``).

    Attributes
    ----------
    drop_fraction : float
        A pre-peak drop is significant when the force falls more than this
        fraction of the running maximum below the last local maximum (5 %:
        above the dynamic noise of a damped DEM platen force).
    min_load : float
        Drops while the local maximum is below this fraction of the peak are
        ignored (seating of the grain on the platens).
    early_fraction : float
        Drops below this fraction of the peak are early (edge and corner
        chipping, seen in every mode); above it they count as fluctuation.
    post_window : float
        The post-peak drop is measured within this travel after the peak, as a
        fraction of the travel at the peak (10 %: "sharp" means at once).
    sharp_drop, large_drop : float
        Post-peak drop (fraction of the peak) for Mode I (0.8: the split
        grain carries next to nothing), Mode II (0.4: it loses a large part
        but the pieces still wedge between the platens); below
        ``large_drop`` the drop votes Mode III.
    few_drops, many_drops : int
        Upper-loading drops for Mode II (2: microcracks damage the grain
        before the main crack), Mode III (5: a sawtooth, the force rising
        while it fluctuates); fewer than ``few_drops`` votes Mode I (a clean
        rise to the main crack).
    min_spheres, min_mass : int, float
        Smallest fragment (see :func:`crushgen.postproc.fragments.fragment_summary`).
    similar_ratio : float
        Second / largest fragment mass for "two fragments of similar size".
    pair_mass : float
        Mass share the two largest fragments must hold for Mode I.
    max_several : int
        Most fragments still "several" (Mode II); more votes Mode III.
    grind_largest : float
        Largest fragment's mass share above which the grain was ground at its
        surface rather than split (Mode III).
    failure_level : float or None
        Which fragments to judge: None, those at the end of the run (the
        study's "finally"); a number f, those at the first record after the
        peak with force below f × peak (the end of the run if none), so the
        extra travel the stop rule adds does not grind the pieces further.
    """

    drop_fraction: float = 0.05
    min_load: float = 0.1
    early_fraction: float = 0.5
    post_window: float = 0.1
    sharp_drop: float = 0.8
    large_drop: float = 0.4
    few_drops: int = 2
    many_drops: int = 5
    min_spheres: int = MIN_SPHERES
    min_mass: float = MIN_MASS
    similar_ratio: float = 0.3
    pair_mass: float = 0.8
    max_several: int = 6
    grind_largest: float = 0.75
    failure_level: float | None = None

    def __post_init__(self) -> None:
        if not 0 < self.large_drop < self.sharp_drop <= 1:
            raise ValueError("need 0 < large_drop < sharp_drop <= 1")
        if not 0 < self.few_drops < self.many_drops:
            raise ValueError("need 0 < few_drops < many_drops")
        fractions = ("drop_fraction", "min_load", "early_fraction", "post_window")
        fractions += ("similar_ratio", "grind_largest")
        for name in fractions:
            if not 0 < getattr(self, name) < 1:
                raise ValueError(f"{name} must lie in (0, 1)")


def _drop_levels(force: np.ndarray, frac: float, floor: float) -> list[float]:
    """Local maxima (N) from which the force fell by more than ``frac`` × running max.

    A hysteresis detector: after a drop fires it rearms only once the force
    has climbed ``frac`` × running max above the dip, so noise on one slope
    is one drop, while every tooth of a sawtooth (rising or flat) counts.
    """
    running = np.maximum.accumulate(force)
    levels: list[float] = []
    armed, hi, lo = True, force[0], force[0]
    for f, m in zip(force, running):
        if armed:
            hi = max(hi, f)
            if hi >= floor and f < hi - frac * m:
                levels.append(float(hi))
                armed, lo = False, f
        else:
            lo = min(lo, f)
            if f > lo + frac * m:
                armed, hi = True, f
    return levels


def _post_peak_drop(travel: np.ndarray, force: np.ndarray, i_peak: int, window: float) -> tuple[float, bool]:
    """Share of the peak lost within ``window`` × travel-at-peak after the peak, and whether the data cover it."""
    x_peak, f_peak = travel[i_peak], force[i_peak]
    after = slice(i_peak + 1, None)
    if window * x_peak <= 0 or not travel[after].size:
        return math.nan, False
    inside = travel[after] <= x_peak * (1 + window)
    covered = bool(travel[-1] >= x_peak * (1 + window))
    if not inside.any():
        # the next record is already past the window: it is the best estimate
        inside[0] = True
    return float(1 - force[after][inside].min() / f_peak), covered


def curve_features(travel, force, criteria: ModeCriteria | None = None) -> dict:
    """Shape features of a force-displacement curve, for :func:`classify`.

    Parameters
    ----------
    travel, force : array_like of float
        Platen travel (any length unit) and force, in time order.
    criteria : ModeCriteria, optional
        Supplies ``drop_fraction``, ``min_load``, ``early_fraction``, ``post_window``.

    Returns
    -------
    dict
        ``peak_force``, ``peak_index``, ``travel_at_peak``;
        ``early_drops``, ``late_drops`` (significant pre-peak drops below /
        above ``early_fraction`` of the peak) and their sum ``pre_peak_drops``;
        ``max_pre_peak_drop`` (deepest dip below the running maximum before the
        peak, as a fraction of the peak); ``post_peak_drop`` (share of the peak
        lost within the post-peak window; NaN without data after the peak);
        ``post_window_covered``; ``end_drop`` (share of the peak lost at the
        last record). Relative features are NaN when the peak force is not
        positive.
    """
    c = criteria or ModeCriteria()
    travel = np.asarray(travel, dtype=float).ravel()
    force = np.asarray(force, dtype=float).ravel()
    if travel.shape != force.shape or not travel.size:
        raise ValueError("travel and force must be non-empty and of equal length")
    i_peak = int(force.argmax())
    f_peak = float(force[i_peak])
    features = {"peak_force": f_peak, "peak_index": i_peak, "travel_at_peak": float(travel[i_peak])}
    if f_peak <= 0:
        nan = math.nan
        features.update(early_drops=nan, late_drops=nan, pre_peak_drops=nan, max_pre_peak_drop=nan,
                        post_peak_drop=nan, post_window_covered=False, end_drop=nan)
        return features
    rising = force[: i_peak + 1]
    levels = np.array(_drop_levels(rising, c.drop_fraction, c.min_load * f_peak))
    early = int((levels < c.early_fraction * f_peak).sum())
    drop, covered = _post_peak_drop(travel, force, i_peak, c.post_window)
    features.update(
        early_drops=early,
        late_drops=int(levels.size - early),
        pre_peak_drops=int(levels.size),
        max_pre_peak_drop=float((np.maximum.accumulate(rising) - rising).max() / f_peak),
        post_peak_drop=drop,
        post_window_covered=covered,
        end_drop=float(1 - force[-1] / f_peak),
    )
    return features


def _known(value) -> bool:
    return value is not None and not (isinstance(value, float) and math.isnan(value))


def drop_vote(features: dict, criteria: ModeCriteria | None = None) -> str | None:
    """Mode the post-peak drop points to (None when unknown)."""
    c = criteria or ModeCriteria()
    drop = features.get("post_peak_drop")
    if not _known(drop):
        return None
    return "I" if drop >= c.sharp_drop else "II" if drop >= c.large_drop else "III"


def fluctuation_vote(features: dict, criteria: ModeCriteria | None = None) -> str | None:
    """Mode the drops of the upper loading branch point to (None when unknown)."""
    c = criteria or ModeCriteria()
    late = features.get("late_drops")
    if not _known(late):
        return None
    return "III" if late >= c.many_drops else "II" if late >= c.few_drops else "I"


def fragment_vote(features: dict, criteria: ModeCriteria | None = None) -> str | None:
    """Mode the fragments point to (None without a fragment summary).

    Checked in this order: two similar pieces (I), then grinding or many
    pieces (III), else several pieces (II).
    """
    c = criteria or ModeCriteria()
    keys = ("fragments", "largest", "ratio", "top_two")
    if not all(_known(features.get(k)) for k in keys):
        return None
    if features["ratio"] >= c.similar_ratio and features["top_two"] >= c.pair_mass:
        return "I"
    count = features["fragments"]
    if count < 2 or count > c.max_several or features["largest"] >= c.grind_largest:
        return "III"
    return "II"


def votes(features: dict, criteria: ModeCriteria | None = None) -> dict[str, str | None]:
    """The three indicators' votes: keys ``drop``, ``fluctuation``, ``fragments``."""
    return {
        "drop": drop_vote(features, criteria),
        "fluctuation": fluctuation_vote(features, criteria),
        "fragments": fragment_vote(features, criteria),
    }


def classify(features: dict, criteria: ModeCriteria | None = None) -> str:
    """Failure mode "I", "II" or "III": the median of the indicators' votes (see the module notes).

    Parameters
    ----------
    features : dict
        Curve features (:func:`curve_features`) and/or a fragment summary
        (:func:`crushgen.postproc.fragments.fragment_summary`); missing or NaN
        entries withdraw that indicator's vote.
    criteria : ModeCriteria, optional
        Thresholds; the defaults when omitted.

    Returns
    -------
    str
        One of ``"I"``, ``"II"``, ``"III"`` for every input.
    """
    ranks = sorted(MODES.index(v) for v in votes(features, criteria).values() if v is not None)
    if len(ranks) % 2 == 0 and (not ranks or ranks[0] != ranks[-1]):
        # a split vote (or no evidence) does not justify an extreme: the intermediate mode
        return "II"
    return MODES[ranks[len(ranks) // 2]]


def _fragment_step(table, criteria: ModeCriteria) -> int | None:
    """Step whose fragments are judged (None: the end of the run)."""
    if criteria.failure_level is None:
        return None
    force = table[LOAD_CELL].to_numpy()
    i_peak = int(force.argmax())
    below = np.flatnonzero(force[i_peak:] < criteria.failure_level * force[i_peak])
    return int(table["step"].iloc[i_peak + below[0]]) if below.size else None


def classify_run(run_dir: str | Path, criteria: ModeCriteria | None = None) -> tuple[str, dict]:
    """Failure mode of a crush from its run directory.

    Parameters
    ----------
    run_dir : str or Path
        A crushgen run directory with platen table, bond table, breaks, spheres.
    criteria : ModeCriteria, optional
        Thresholds; the defaults when omitted.

    Returns
    -------
    tuple of (str, dict)
        The mode and every feature used: curve features, the fragment summary
        at ``fragment_step`` (None = end of the run) and the three votes
        (``vote_drop``, ``vote_fluctuation``, ``vote_fragments``).
    """
    c = criteria or ModeCriteria()
    table = force_displacement(run_dir)
    features = curve_features(table["travel"], table[LOAD_CELL], c)
    step = _fragment_step(table, c)
    features.update(fragment_summary(fragments_at(run_dir, step), c.min_spheres, c.min_mass))
    features["fragment_step"] = step
    features.update({f"vote_{k}": v for k, v in votes(features, c).items()})
    return classify(features, c), features


def criteria_dict(criteria: ModeCriteria | None = None) -> dict:
    """The thresholds as a plain dict (to store next to results)."""
    return asdict(criteria or ModeCriteria())


def classify_for_record(run_dir: str | Path, criteria: ModeCriteria | None = None) -> tuple[str, dict, dict]:
    """The mode, features and thresholds of a crush, as ``crushgen archive`` stores them with its copy."""
    mode, features = classify_run(run_dir, criteria)
    return mode, features, criteria_dict(criteria)


#: features whose null in a stored record means "none", not a number that could not be computed
_NULLABLE = ("fragment_step", "vote_drop", "vote_fluctuation", "vote_fragments")


def failure_mode(run_dir: "str | Path | RunDir", criteria: ModeCriteria | None = None) -> tuple[str, dict, str]:
    """Failure mode of a crush: classified from its outputs when they are at hand, else read from the
    record a light copy keeps (``crushgen archive`` classified it from the original).

    Returns
    -------
    tuple of (str, dict, str)
        The mode, its features (as :func:`classify_run` gives them) and where it came from:
        ``"outputs"`` or ``"record"``.

    Raises
    ------
    MissingData
        When the run has neither its outputs nor a record.
    DataError
        When the record was classified with other thresholds than ``criteria`` (its features cannot be
        judged again without the outputs), or is damaged.
    """
    run = as_run(run_dir)
    if run.has_outputs():
        return (*classify_run(run.path, criteria), "outputs")
    record = run.stored_failure_mode()
    if record is None:
        raise MissingData(f"{run.path}: neither LAMMPS's outputs nor a {FAILURE_MODE}: its failure mode needs the "
                          "original run directory (a light copy made with `crushgen archive` keeps the mode)", run.path)
    wanted = criteria_dict(criteria)
    if record["criteria"] != wanted:
        changed = sorted(k for k in wanted.keys() | record["criteria"].keys()
                         if record["criteria"].get(k) != wanted.get(k))
        raise DataError(f"{run / FAILURE_MODE}: classified with other thresholds ({', '.join(changed)}); "
                        "classifying again needs the original run directory", run / FAILURE_MODE)
    if record["mode"] not in MODES:
        raise DataError(f"{run / FAILURE_MODE}: damaged failure-mode record: mode {record['mode']!r} "
                        f"is not one of {', '.join(MODES)}", run / FAILURE_MODE)
    features = {k: math.nan if v is None and k not in _NULLABLE else v for k, v in record["features"].items()}
    return record["mode"], features, "record"
