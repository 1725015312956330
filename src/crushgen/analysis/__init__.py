"""Statistics of many crushes: Weibull fits, the size effect, failure modes, and a sweep's report.

Above :mod:`crushgen.runs`: it reads sweeps through :class:`crushgen.store.Sweep` and single
crushes through :mod:`crushgen.postproc`, and never starts LAMMPS.
"""
