"""From the study's PFC micro-parameters to LAMMPS ``bpm/rotational`` and ``granular`` coefficients.

PFC's linear parallel bond of radius R̄ and length L = r1 + r2 has normal and
shear stiffness per unit area k̄n = E*/L and k̄s = k̄n/κ (κ = k̄n/k̄s), area
Ā = πR̄², second moment Ī = πR̄⁴/4 and polar moment J̄ = πR̄⁴/2 (the study's
Eq. 9 prints Ī = πR̄⁴/2, a typo: a circle's second moment is πR̄⁴/4).  With
``normalize yes`` LAMMPS's radial and shear forces are Kr (r - r0)/r0, so

* Kr = E* Ā,  Ks = Kr/κ                     (force units)
* Kb = k̄n Ī = E* Ī/L,  Kt = k̄s J̄ = E* J̄/(κL)   (force × length / rad)

and the breaking limits for pure tension, shear, bending and twist are

* Fcr = σ̄c Ā,  Fcs = c̄ Ā,  Tcb = σ̄c Ī/R̄,  Tct = c̄ J̄/R̄.

LAMMPS breaks a bond when Fr/Fcr + |Fs|/Fcs + |Tb|/Tcb + |Tt|/Tct ≥ 1, an
additive (more conservative) envelope than PFC's separate tensile and
Mohr-Coulomb shear checks; see docs/model.md.

Unbonded contacts follow PFC's linear model with the same deformability
method: kn = E* π r̄²/(r1 + r2) between spheres (r̄ the mean radius) and
kn = E* π r²/r against a platen, kt = kn/κ.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..config import LoadingConfig, MaterialConfig


def sphere_mass(radius: np.ndarray | float, density: float) -> np.ndarray | float:
    return density * 4.0 / 3.0 * np.pi * np.asarray(radius) ** 3


def bond_coefficients(
    types: pd.DataFrame, material: MaterialConfig, loading: LoadingConfig, density: float,
    floor_radius: float = 0.0,
) -> pd.DataFrame:
    """The 12 ``bond_coeff`` values of every bond type (SI units).

    ``density`` is the (scaled) density that LAMMPS uses for masses; the bond
    damping is a fraction of critical damping for that mass, so that density
    scaling does not silently change it.  ``floor_radius``: spheres smaller than it
    carry its sphere's mass (:func:`sphere_densities`), which the damping follows too.
    """
    e = material.effective_modulus * material.stiffness_scale
    kappa = material.stiffness_ratio
    rb, length = types["radius"].to_numpy(), types["length"].to_numpy()
    area = np.pi * rb**2
    inertia = np.pi * rb**4 / 4.0
    polar = np.pi * rb**4 / 2.0
    kr = e * area
    ks = kr / kappa
    kb = e * inertia / length
    kt = e * polar / (kappa * length)
    sig, coh = types["tensile_strength"].to_numpy(), types["cohesion"].to_numpy()

    # damping: a fraction of critical for the two spheres the bond joins (r ≈ L/2)
    sphere_r = length / 2.0
    m_eff = sphere_mass(np.maximum(sphere_r, floor_radius), density) / 2.0
    i_eff = 0.4 * m_eff * sphere_r**2
    zeta = loading.bond_damping
    return pd.DataFrame(
        {
            "type": types["type"].to_numpy(),
            "kr": kr,
            "ks": ks,
            "kt": kt,
            "kb": kb,
            "fcr": sig * area,
            "fcs": coh * area,
            "tct": coh * polar / rb,
            "tcb": sig * inertia / rb,
            "gn": 2.0 * zeta * np.sqrt(m_eff * kr / length),
            "gs": 2.0 * zeta * np.sqrt(m_eff * ks / length),
            "gr": 4.0 * zeta * np.sqrt(i_eff * kb) / length,
            # bpm/rotational applies the rolling damping torque through the bond vector
            # (0.5 gr L ω) but the twisting one without it (0.5 gt ω)
            "gt": 4.0 * zeta * np.sqrt(i_eff * kt),
        }
    )


@dataclass(frozen=True)
class ContactStiffness:
    kn_pair: float  # N/m, sphere-sphere
    kt_pair: float
    kn_wall: float  # N/m, sphere-platen
    kt_wall: float


def contact_stiffness(material: MaterialConfig, mean_radius: float) -> ContactStiffness:
    e = material.effective_modulus * material.stiffness_scale
    kn_pair = e * np.pi * mean_radius**2 / (2.0 * mean_radius)
    kn_wall = e * np.pi * mean_radius**2 / mean_radius
    k = material.stiffness_ratio
    return ContactStiffness(kn_pair, kn_pair / k, kn_wall, kn_wall / k)


def mass_floor_radius(min_radius: float, mean_radius: float, mass_floor: float) -> float:
    """The radius whose sphere is the lightest once no sphere is lighter than ``mass_floor`` × the
    mass of a sphere of ``mean_radius`` (``loading.mass_floor``; 0: ``min_radius``, the true masses)."""
    return max(float(min_radius), float(mass_floor) ** (1.0 / 3.0) * float(mean_radius))


def sphere_densities(radii: np.ndarray, density: float, floor_radius: float) -> np.ndarray:
    """Each sphere's density: ``density``, raised for spheres smaller than ``floor_radius`` so that
    each has the mass of a sphere of that radius."""
    radii = np.asarray(radii, dtype=float)
    return density * np.maximum(1.0, (float(floor_radius) / radii) ** 3)


def critical_timestep(material: MaterialConfig, min_radius: float, density: float) -> float:
    """sqrt(m/k) of the smallest sphere against its stiffest spring (a platen contact)."""
    e = material.effective_modulus * material.stiffness_scale
    k = e * np.pi * min_radius
    return float(np.sqrt(sphere_mass(min_radius, density) / k))
