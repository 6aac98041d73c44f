"""Estimators: the three families that annotate real videos (video depth, normals, optical flow).

Each family has one small interface (base.py); built-ins and third-party plug-ins are registered by
name (dataengine.plugins, entry point groups `dataengine.depth_estimators`,
`dataengine.normal_estimators`, `dataengine.flow_estimators`) and run by the family annotators
`depth`, `normals` and `flow` (dataengine/annotators/estimated.py). See docs/estimators.md.
"""

from .base import (FAMILIES, DepthResult, EstimatorParams, FlowResult, MissingInput, NormalResult,
                   make_estimator)

__all__ = ["FAMILIES", "DepthResult", "EstimatorParams", "FlowResult", "MissingInput",
           "NormalResult", "make_estimator"]
