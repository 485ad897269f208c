"""ostlab.refimpl.fast: the event-driven fast engine (SPEC.md chapter 19) and fast coordination (15.1).

Derived versions of the reference (CONTRIBUTING.md): the same rules computed another way, with an
event stream identical to the step engine's (R1901).  ``engine`` runs every protocol (faulty runs
too); ``logics`` and ``variants`` are the fast logics of CCP, HCP and the CCP variants; ``faults``
composes them with the fault layer; ``coord`` computes R701-R706's schedule quickly (R1506).
Importing this package loads nothing (R1950).
"""
