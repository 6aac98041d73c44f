"""The released TesserAct checkpoint layout, and loading it (or CogVideoX-5b-I2V) from a local folder.

Released layout (a diffusers model folder): `config.json` in CogVideoX form with in_channels = 2C
(v_t, v_0) and `diffusion_pytorch_model.safetensors` (or shards + `.index.json`) holding the stock
CogVideoX parameters at the top level plus `patch_embed.depth_proj.weight`,
`patch_embed.normal_proj.weight` (bias-free, C*2 inputs each), `dn_out_proj.model.{0,2,4}.*` and
`dn_out.model.{0,2}.*`. This model keeps the backbone under `transformer.` and has one patch
projection whose input columns are [rgb | depth | normal]: the mapping concatenates the three
projections (an exact equivalence: the release sums their outputs). A CogVideoX-5b-I2V folder has
no depth/normal projectors or DN head: those start at zero / fresh, as when TesserAct training began.
Nothing is downloaded: a missing folder or file is a named error.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from dataengine.errors import InputError
from dataengine.models.weights import check_folder

from .model import ModelConfig, RGBDNTransformer

PROJ = "patch_embed.proj.weight"
EXTRA_PROJ = ("patch_embed.depth_proj.weight", "patch_embed.normal_proj.weight")
HEAD_PREFIXES = ("dn_out_proj.", "dn_out.")


def config_from_released(cfg: dict, **overrides) -> ModelConfig:
    """Our ModelConfig from a released (CogVideoX-form) config.json."""
    try:
        frames = (cfg["sample_frames"] - 1) // cfg.get("temporal_compression_ratio", 4) + 1
        return ModelConfig(layers=cfg["num_layers"], heads=cfg["num_attention_heads"],
                           head_dim=cfg["attention_head_dim"], latent_channels=cfg["out_channels"],
                           text_dim=cfg["text_embed_dim"], max_text_tokens=cfg["max_text_seq_length"],
                           time_embed_dim=cfg["time_embed_dim"], sample_frames=frames,
                           sample_height=cfg["sample_height"], sample_width=cfg["sample_width"],
                           patch=cfg["patch_size"],
                           learned_positions=bool(cfg.get("use_learned_positional_embeddings", False)),
                           **overrides)
    except KeyError as exc:
        raise InputError(f"config.json lacks {exc} (expected a CogVideoX transformer config)") from None


def released_config(model: RGBDNTransformer) -> dict:
    """The CogVideoX-form config.json of the released layout for this model."""
    cfg = dict(model.transformer.config)
    cfg["in_channels"] = 2 * model.cfg.latent_channels
    return {k: v for k, v in cfg.items() if not k.startswith("_")}


def to_released(state: dict[str, torch.Tensor], C: int) -> dict[str, torch.Tensor]:
    """Our state dict -> the released parameter names."""
    out = {}
    for key, value in state.items():
        if key.startswith(HEAD_PREFIXES):
            out[key] = value
        elif key == "transformer." + PROJ:
            rgb, depth, normal = (v.contiguous() for v in value.split(2 * C, dim=1))
            out[PROJ], out[EXTRA_PROJ[0]], out[EXTRA_PROJ[1]] = rgb, depth, normal
        else:
            out[key.removeprefix("transformer.")] = value
    return out


def from_released(state: dict[str, torch.Tensor], C: int) -> dict[str, torch.Tensor]:
    """Released (or CogVideoX-I2V) parameter names -> ours; missing depth/normal projectors are zero."""
    out, proj = {}, state.get(PROJ)
    if proj is None or proj.shape[1] != 2 * C:
        raise InputError(f"{PROJ}: expected [width, {2 * C}, p, p], got "
                         f"{None if proj is None else list(proj.shape)}")
    extra = [state.get(k, torch.zeros_like(proj)) for k in EXTRA_PROJ]
    for key, value in state.items():
        if key.startswith(HEAD_PREFIXES):
            out[key] = value
        elif key not in (PROJ, *EXTRA_PROJ):
            out["transformer." + key] = value
    out["transformer." + PROJ] = torch.cat([proj, *extra], dim=1)
    return out


def load_released(folder: str | Path, **overrides) -> RGBDNTransformer:
    """A model from a local released-layout folder (TesserAct, or CogVideoX-5b-I2V's transformer)."""
    from safetensors.torch import load_file

    root = check_folder(folder, "world model weights")
    cfg = config_from_released(json.loads((root / "config.json").read_text()), **overrides)
    state: dict[str, torch.Tensor] = {}
    for f in _weight_files(root):
        state.update(load_file(str(f)))
    model = RGBDNTransformer(cfg)
    mapped = from_released(state, cfg.latent_channels)
    fresh_head = not any(k.startswith(HEAD_PREFIXES) for k in mapped)
    missing, unexpected = model.load_state_dict(mapped, strict=False)
    missing = [k for k in missing if not (fresh_head and k.startswith(HEAD_PREFIXES))]
    if missing or unexpected:
        raise InputError(f"{root}: weights do not fit the model: missing {missing[:5]}, "
                         f"unexpected {unexpected[:5]}")
    return model


def save_released(model: RGBDNTransformer, folder: str | Path) -> Path:
    """Write the model in the released layout (for interchange and for testing the mapping)."""
    from safetensors.torch import save_file

    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    state = to_released({k: v.detach().contiguous() for k, v in model.state_dict().items()},
                        model.cfg.latent_channels)
    save_file(state, str(root / "diffusion_pytorch_model.safetensors"))
    (root / "config.json").write_text(json.dumps(released_config(model), indent=1, sort_keys=True))
    return root


def _weight_files(root: Path) -> list[Path]:
    index = root / "diffusion_pytorch_model.safetensors.index.json"
    if index.is_file():
        names = sorted(set(json.loads(index.read_text())["weight_map"].values()))
        missing = [n for n in names if not (root / n).is_file()]
        if missing:
            raise InputError(f"{root}: the shard index names missing files {missing[:3]}")
        return [root / n for n in names]
    single = root / "diffusion_pytorch_model.safetensors"
    if not single.is_file():
        raise InputError(f"{root}: no diffusion_pytorch_model.safetensors (or its .index.json)")
    return [single]
