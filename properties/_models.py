"""R1701: the protocols the model checker has a model for (CCP and its variants in ``_model``, HCP in ``_model_hcp``)."""

from __future__ import annotations

from ._model import CCPBatchModel, CCPCoordinatorModel, CCPModel
from ._model_hcp import HCPModel

__all__ = ["MODELS"]

#: R1701: the protocols the checker has a model for.
MODELS: dict[str, type] = {"ccp": CCPModel, "ccp-coordinator": CCPCoordinatorModel, "ccp-batch": CCPBatchModel,
                           "hcp": HCPModel}
