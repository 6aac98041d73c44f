"""The instruction as one vector: the offline all-MiniLM-L6-v2 encoder the CPU world-model presets
use (world_model/common/text.py), mean-pooled over the instruction's tokens (how that model is
meant to be used as a sentence embedding). Embeddings are cached per instruction: a task has a
handful of phrasings, and the policy asks at every keyframe.
"""

from __future__ import annotations

import torch

TEXT_DIM = 384
MAX_TOKENS = 32


class InstructionEmbedder:
    def __init__(self):
        self._encoder = None
        self._cache: dict[str, torch.Tensor] = {}

    def __call__(self, instructions: list[str]) -> torch.Tensor:
        """[B, 384] float32, one row per instruction."""
        todo = sorted({s for s in instructions if s not in self._cache})
        if todo:
            if self._encoder is None:
                from world_model.common.text import MiniLMText

                self._encoder = MiniLMText(MAX_TOKENS)
            tokens = self._encoder(todo)                              # [n, T, 384], zero past the end
            counts = (tokens.abs().sum(-1) > 0).sum(1, keepdim=True).clamp(min=1)
            for s, emb in zip(todo, tokens.sum(1) / counts):
                self._cache[s] = emb
        return torch.stack([self._cache[s] for s in instructions])
