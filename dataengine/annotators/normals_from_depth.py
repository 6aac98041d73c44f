"""`normals_from_depth`: an alias of the `normals` annotator with the `from_depth` estimator, kept
for recipes that name it. One route computes normals from depth, so both names give the same
arrays and the same provenance (`estimators/normals_from_depth.py`).

Like `normals`, a camera without metric depth is an error unless `if_missing: skip` (the old
route skipped cameras without depth in silence)."""

from __future__ import annotations

from typing import Literal

from .estimated import NormalsAnnotator


class NormalsFromDepth(NormalsAnnotator):
    class Params(NormalsAnnotator.Params):
        estimator: Literal["from_depth"] = "from_depth"
