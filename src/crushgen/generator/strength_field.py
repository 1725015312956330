"""Spatially correlated bond strength: a Gaussian random field over the grain.

Rock strength is not independent from one bond to the next: mineral grains,
veins and weathered zones make neighbouring bonds alike.  The field is drawn by
random Fourier features (a stationary Gaussian field with squared-exponential
covariance exp(-h²/2ℓ²)) and mixed with each bond's own normal score, so the
Weibull marginal of the strengths is kept exactly and the same uniform draws
serve every correlation setting (common random numbers).
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr, ndtri

#: cosine features; the field's one-point law is Gaussian to within a few per cent at this count
FEATURES = 512


def gaussian_field(points: np.ndarray, length: float, rng: np.random.Generator) -> np.ndarray:
    """One realisation at ``points`` (n, 3) of a unit-variance field with correlation length ``length``."""
    k = rng.normal(scale=1.0 / length, size=(FEATURES, 3))
    phase = rng.uniform(0.0, 2.0 * np.pi, size=FEATURES)
    return np.sqrt(2.0 / FEATURES) * np.cos(points @ k.T + phase).sum(axis=1)


def correlate(u: np.ndarray, points: np.ndarray, fraction: float, length: float,
              rng: np.random.Generator) -> np.ndarray:
    """Uniform draws whose normal scores carry ``fraction`` of their variance in a correlated field."""
    if fraction <= 0.0 or len(u) == 0:
        return u
    z = np.sqrt(1.0 - fraction) * ndtri(u) + np.sqrt(fraction) * gaussian_field(points, length, rng)
    return np.clip(ndtr(z), 1e-12, 1.0 - 1e-12)
