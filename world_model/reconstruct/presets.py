"""The paper's loss weights (supplementary table) and how they map onto our solver.

Table columns -> loss terms (the paper names the terms lambda_cd, lambda_cb, lambda_rd, lambda_rb but
tabulates lambda_d, lambda_b, lambda_g1, lambda_g2; we read d/b as the consistency term's dynamic and
background weights and g1/g2 as the regularisation towards the Generated depth, dynamic/background):

    lambda_cd = lambda_d,  lambda_cb = lambda_b,  lambda_rd = lambda_g1,  lambda_rb = lambda_g2.

Scale: all terms are on log-depth (the unknown of the normal integration), so they measure relative
depth error and do not depend on metric units. The normal term keeps its perspective factor
s = -f (n . r) ~ f, i.e. it grows with f^2: it measures slope per unit of normalised image
coordinate, and a data weight lambda then acts over a length of about f / sqrt(lambda) pixels, the
same fraction of the image at any resolution. The paper's values are used as they are.
"""

from __future__ import annotations

from dataclasses import dataclass, replace


@dataclass(frozen=True)
class TemporalWeights:
    lambda_cd: float            # consistency with the previous refined frame, dynamic pixels
    lambda_cb: float            # consistency, background pixels
    lambda_rd: float            # regularisation towards the given depth, dynamic pixels
    lambda_rb: float            # regularisation, background pixels
    flow_threshold: float = 1.0 # c: static where the flow magnitude is at most c pixels
    k: float = 2.0              # bilateral sharpness

    def with_(self, **kw) -> "TemporalWeights":
        return replace(self, **kw)


PRESETS = {
    "rt1": TemporalWeights(20.0, 200.0, 20.0, 20.0),
    "bridge": TemporalWeights(20.0, 200.0, 20.0, 20.0),
    "rlbench": TemporalWeights(20.0, 200.0, 2.0, 2.0),
}
PRESETS["rt1_bridge"] = PRESETS["rt1"]


def get_preset(name: str | TemporalWeights) -> TemporalWeights:
    if isinstance(name, TemporalWeights):
        return name
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}") from None
