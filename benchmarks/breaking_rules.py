"""Draw the failure envelopes of PFC's parallel bond and LAMMPS's bpm/rotational bond.

Both in the plane of the normal load a = σ̄/σ̄c (tension positive) and the shear load b = τ̄/c̄,
without bending or twist.  LAMMPS breaks when a + b ≥ 1 (its normal term is negative under
compression); PFC when a ≥ 1 or b ≥ 1 − a (σ̄c/c̄) tan φ̄ (Mohr-Coulomb).  Writes
docs/breaking-rules.png and prints the worked example of docs/model.md.

    python benchmarks/breaking_rules.py [--cohesion-ratio 1.0] [--phi 55]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from crushgen.canvas import new_figure, save_png


def lammps_breaks(a: float, b: float) -> bool:
    return a + b >= 1.0


def pfc_breaks(a: float, b: float, cohesion_ratio: float, phi_deg: float) -> bool:
    return a >= 1.0 or b >= 1.0 - a * math.tan(math.radians(phi_deg)) / cohesion_ratio


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cohesion-ratio", type=float, default=1.0, help="c̄/σ̄c (crushgen's bonds.cohesion_ratio)")
    ap.add_argument("--phi", type=float, default=55.0, help="PFC's friction angle φ̄ (deg)")
    ap.add_argument("--out", type=Path, default=Path(__file__).parents[1] / "docs" / "breaking-rules.png")
    args = ap.parse_args()
    slope = math.tan(math.radians(args.phi)) / args.cohesion_ratio
    zero_shear = 1.0 / slope
    print(f"PFC's shear capacity falls with slope {slope:.3f} and is 0 at a = {zero_shear:.3f}")
    for a, b in ((0.6, 0.2), (-0.5, 1.6), (0.0, 1.0)):
        print(f"a = {a:+.1f}, b = {b:.1f}: LAMMPS breaks {lammps_breaks(a, b)}, "
              f"PFC breaks {pfc_breaks(a, b, args.cohesion_ratio, args.phi)}")
    a = np.linspace(-1.5, 1.0, 300)
    fig, (ax,) = new_figure(5.6, 4.4)
    ax.plot(a, 1.0 - a, color="#1f77b4", label="LAMMPS bpm/rotational: a + b = 1")
    pfc = np.clip(1.0 - slope * a, 0.0, None)
    ax.plot(np.append(a[a <= zero_shear], [zero_shear, 1.0, 1.0]),
            np.append(pfc[a <= zero_shear], [0.0, 0.0, 0.0]), color="#d62728",
            label=f"PFC parallel bond: b = 1 − {slope:.2f} a, a = 1")
    ax.scatter([0.6], [0.2], color="k", zorder=3)
    ax.annotate("a = 0.6, b = 0.2: PFC breaks, LAMMPS does not", (0.6, 0.2), (-1.45, 0.1), fontsize=8,
                arrowprops={"arrowstyle": "->", "lw": 0.7})
    ax.set_xlabel("normal load a = σ̄ / σ̄c  (tension > 0)")
    ax.set_ylabel("shear load b = τ̄ / c̄")
    ax.set_title(f"Bond failure envelopes (c̄/σ̄c = {args.cohesion_ratio:g}, φ̄ = {args.phi:g}°)", fontsize=10)
    ax.set_xlim(-1.5, 1.1)
    ax.set_ylim(0, 3.2)
    ax.axvline(0, color="0.8", lw=0.6)
    ax.legend(fontsize=8, loc="upper right")
    save_png(fig, args.out)
    print(f"figure: {args.out}")


if __name__ == "__main__":
    main()
