"""Loading a world-model run for sampling: a training run folder (opened by
world_model/common/run_folder.py as run_config.RUN_KIND) or a released TesserAct /
CogVideoX-5b-I2V folder (pipeline.py). What generate, sample, evaluate (Tables 2 and 3, the
RGB-only baseline), the planner and the benchmarks load a model through.

    pipe = load_pipeline(run)                 # a TesserActPipeline
    model, schedule, codec, text, config, checkpoint = load_run(run)
"""

from __future__ import annotations

from pathlib import Path

from dataengine.api import InputError
from world_model.common.run_folder import open_run

from . import batches
from .pipeline import TesserActPipeline


def load_run(run: Path, weights: str = "ema"):
    """(model in eval mode, schedule, codec, text encoder, train config dict, checkpoint folder).
    The run folder is untrusted: its config is checked (run_config.py) and its weights' header
    compared with the model the config describes before anything is built or loaded."""
    from world_model.common.text import MiniLMText, T5Text

    from .codec import make_codec
    from .model import RGBDNTransformer
    from .pipeline import is_released_folder, load_released_run
    from .run_config import RUN_KIND, model_config_of
    from .schedule import Schedule

    if weights not in ("model", "ema"):
        raise ValueError(f"weights must be 'model' or 'ema', got {weights!r}")
    if is_released_folder(run):     # a released TesserAct / CogVideoX-5b-I2V folder (pipeline.py)
        return load_released_run(run)
    opened = open_run(run, RUN_KIND, (weights,))
    rc, mcfg, where = opened.typed, model_config_of(opened.typed), opened.checkpoint / "config.json"
    codec = make_codec(rc.codec.model_dump())
    if codec.channels != mcfg.latent_channels:
        raise InputError(f"{where}: model.latent_channels {mcfg.latent_channels}, the codec "
                         f"{rc.codec.name} gives {codec.channels}")
    text = T5Text(rc.text.folder, mcfg.max_text_tokens) if rc.text.folder else MiniLMText(mcfg.max_text_tokens)
    if text.dim != mcfg.text_dim:
        raise InputError(f"{where}: model.text_dim {mcfg.text_dim}, the text encoder gives {text.dim}")
    model = RGBDNTransformer(mcfg)
    model.load_state_dict(opened.tensors[weights])
    return model.eval(), Schedule(rc.train.objective), codec, text, opened.config["train"], opened.checkpoint


def load_pipeline(run: Path) -> TesserActPipeline:
    """The run (or released folder) as a TesserActPipeline (pipeline.py)."""
    return TesserActPipeline.from_loaded(load_run(run), run)


def run_modalities(train_cfg: dict) -> tuple[str, ...]:
    """What a run learnt (runs from before the option learnt all three)."""
    return tuple(train_cfg.get("modalities", batches.MODALITIES))
