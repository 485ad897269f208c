"""Protocol logics by name: the code bound to each protocol's tables (R602)."""

from __future__ import annotations

from .ccp import CCPLogic
from .ccp_variants import BatchLogic, CoordinatorLogic
from .hcp import HCPLogic

__all__ = ["LOGICS", "get_logic"]

LOGICS: dict[str, type] = {"ccp": CCPLogic, "hcp": HCPLogic, "ccp-coordinator": CoordinatorLogic,
                          "ccp-batch": BatchLogic}


def get_logic(name: str) -> type:
    """The logic class implementing protocol ``name``'s tables."""
    try:
        return LOGICS[name]
    except KeyError:
        raise KeyError(f"no reference logic for protocol {name!r}") from None
