"""The test suite's reference data, in the manner of MDAnalysis's test data: small, and read by tests only.

* ``campaigns/``: trimmed copies of shipped campaigns (results tables and definitions; one packed
  campaign, ``campaign-2500-912-seed2-reference``, with its runs table);
* ``diagnoses/``: the stage records of a shipped diagnosis;
* ``inspect/``: foreign LAMMPS dumps; ``debian12-lmp-help.txt``: the help of an ``lmp`` without BPM.

Where each came from is in ``README.md``.
"""

from pathlib import Path

DATA = Path(__file__).resolve().parent
CAMPAIGNS = DATA / "campaigns"
