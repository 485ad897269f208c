"""ostlab.spec: the executable specification of the Object-Sorting Task and its protocols.

Rules live in ``SPEC.md`` (numbered R...); each function's docstring cites the rule it states.
This package imports nothing else of ostlab.
"""

SPEC_VERSION = "2.0.0"

__all__ = ["SPEC_VERSION"]
