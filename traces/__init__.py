"""ostlab.traces: record runs to MCAP, replay, diff and view them (imports spec only)."""

__all__: list[str] = []
