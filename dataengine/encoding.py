"""How a sample's arrays are encoded: the recipe's `encoding:` section and what `encode_clip` takes
(one class for both; docs/design/encodings.md says how the defaults were chosen)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class Encoding(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    rgb: Literal["png", "h264"] = "png"
    depth: Literal["png16", "npy"] = "png16"    # png16 falls back to npy when a clip does not fit
    normal: Literal["png16", "npy"] = "png16"
    flow: Literal["png16", "npy"] = "png16"     # 16-bit, 1/64 px steps (npy beyond +-512 px)
    png_level: int = Field(1, ge=0, le=9)       # zlib level for PNG members
    h264_crf: int = Field(18, ge=0, le=51)
