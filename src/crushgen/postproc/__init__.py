"""Parsing LAMMPS output into strength and bond-break records: platen table, breaks, log, dumps, fragments.

It reads files only (never ``crushgen.runs`` or ``crushgen.generator``), so it also works on run
directories copied from a cluster and on dumps crushgen did not write.
"""
