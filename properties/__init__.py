"""ostlab.properties: Hypothesis strategies and trace predicates (imports spec and traces only)."""

__all__: list[str] = []
