"""The released TesserAct checkpoint layout, and loading it (or CogVideoX-5b-I2V) from a local folder.

Released layout (a diffusers model folder, what `transformer.save_pretrained(..., max_shard_size=
"5GB")` writes at the end of the release's `tesseract/i2v_depth_normal_sft.py`): `config.json` in
CogVideoX form and `diffusion_pytorch_model.safetensors` (or shards + `.index.json`), bf16 when
trained in bf16, holding the stock CogVideoX parameters at the top level plus
`patch_embed.depth_proj.weight`, `patch_embed.normal_proj.weight` (bias-free, 2C inputs each),
`dn_out_proj.model.{0,2,4}.*` and `dn_out.model.{0,2}.*`.

The saved config is the base's, not what the model ran with: the training script deletes
`patch_embed.pos_embedding` (`--ignore_learned_positional_embeddings`) and widens `in_channels` on
the in-memory config object only, so `config.json` keeps `use_learned_positional_embeddings: true`
and the base's `in_channels` (2C) while the weights have no `pos_embedding`; its inference script
(`inference/inference_rgbdn_sft.py`) builds the model from that config, then deletes
`pos_embedding` and fixes the flags in memory. So the release runs with RoPE only, and so does a
model loaded here by default; `save_released` writes the config the same way (a folder the
release's inference opens).

This model keeps the backbone under `transformer.` and has one patch projection whose input
columns are [rgb | depth | normal]: the mapping concatenates the three projections (an exact
equivalence: the release sums their outputs). A CogVideoX-5b-I2V folder has no depth/normal
projectors or DN head: those start at zero / fresh, as when TesserAct training began, and its
learned positions are dropped as the release drops them. Nothing is downloaded: a missing folder
or file is a named error.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from dataengine.api import InputError, check_folder

from .model import ModelConfig, RGBDNTransformer

PROJ = "patch_embed.proj.weight"
EXTRA_PROJ = ("patch_embed.depth_proj.weight", "patch_embed.normal_proj.weight")
POSITIONS = "patch_embed.pos_embedding"
HEAD_PREFIXES = ("dn_out_proj.", "dn_out.")
WEIGHTS = "diffusion_pytorch_model.safetensors"
INDEX = WEIGHTS + ".index.json"


def config_from_released(cfg: dict, **overrides) -> ModelConfig:
    """Our ModelConfig from a released (CogVideoX-form) config.json. Learned positions are off
    whatever the file says (the release saves the base's `true` but runs without them);
    `learned_positions=True` in `overrides` keeps a CogVideoX base's."""
    try:
        frames = (cfg["sample_frames"] - 1) // cfg.get("temporal_compression_ratio", 4) + 1
        fields = dict(layers=cfg["num_layers"], heads=cfg["num_attention_heads"],
                      head_dim=cfg["attention_head_dim"], latent_channels=cfg["out_channels"],
                      text_dim=cfg["text_embed_dim"], max_text_tokens=cfg["max_text_seq_length"],
                      time_embed_dim=cfg["time_embed_dim"], sample_frames=frames,
                      sample_height=cfg["sample_height"], sample_width=cfg["sample_width"],
                      patch=cfg["patch_size"], learned_positions=False)
    except KeyError as exc:
        raise InputError(f"config.json lacks {exc} (expected a CogVideoX transformer config)") from None
    if not cfg.get("use_rotary_positional_embeddings", True):
        raise InputError("config.json: use_rotary_positional_embeddings is false (CogVideoX-2b style); "
                         "TesserAct is built on the RoPE models (CogVideoX-5b-I2V)")
    return ModelConfig(**{**fields, **overrides})


def released_config(model: RGBDNTransformer) -> dict:
    """The config.json the release's training script saves for this model: the CogVideoX base's
    form, in_channels = 2C (v_t, v_0) and use_learned_positional_embeddings true (the release's
    inference deletes `patch_embed.pos_embedding`, which only that flag creates)."""
    import diffusers

    cfg = {k: v for k, v in dict(model.transformer.config).items() if not k.startswith("_")}
    cfg.update(in_channels=2 * model.cfg.latent_channels, use_learned_positional_embeddings=True,
               use_rotary_positional_embeddings=True)
    return {"_class_name": "CogVideoXTransformer3DModel", "_diffusers_version": diffusers.__version__,
            **cfg}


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


def from_released(state: dict[str, torch.Tensor], C: int, keep_positions: bool = False) -> dict[str, torch.Tensor]:
    """Released (or CogVideoX-I2V) parameter names -> ours; missing depth/normal projectors are
    zero; a base's learned positions are dropped unless `keep_positions`."""
    out, proj = {}, state.get(PROJ)
    if proj is None or proj.shape[1] != 2 * C:
        raise InputError(f"{PROJ}: expected [width, {2 * C}, p, p], got "
                         f"{None if proj is None else list(proj.shape)}")
    extra = [state.get(k, torch.zeros_like(proj)) for k in EXTRA_PROJ]
    for key, value in state.items():
        if key.startswith(HEAD_PREFIXES):
            out[key] = value
        elif key not in (PROJ, *EXTRA_PROJ) and (keep_positions or key != POSITIONS):
            out["transformer." + key] = value
    out["transformer." + PROJ] = torch.cat([proj, *extra], dim=1)
    return out


def load_released(folder: str | Path, dtype: torch.dtype = torch.float32, **overrides) -> RGBDNTransformer:
    """A model from a local released-layout folder (TesserAct, or CogVideoX-5b-I2V's transformer):
    the config as saved, sharded or not, fp32 or bf16 weights (cast to `dtype`)."""
    root = check_folder(folder, "world model weights")
    cfg = config_from_released(_read_config(root), **overrides)
    state = read_weights(root)
    if cfg.learned_positions and POSITIONS not in state:
        raise InputError(f"{root}: learned_positions=True, but the weights have no {POSITIONS} "
                         f"(a TesserAct checkpoint is trained without them)")
    model = RGBDNTransformer(cfg)
    mapped = from_released(state, cfg.latent_channels, keep_positions=cfg.learned_positions)
    fresh_head = not any(k.startswith(HEAD_PREFIXES) for k in mapped)
    missing, unexpected = model.load_state_dict(mapped, strict=False)
    missing = [k for k in missing if not (fresh_head and k.startswith(HEAD_PREFIXES))]
    if missing or unexpected:
        raise InputError(f"{root}: weights do not fit the model: missing {missing[:5]}, "
                         f"unexpected {unexpected[:5]}")
    return model.to(dtype)


def save_released(model: RGBDNTransformer, folder: str | Path, dtype: torch.dtype | None = None,
                  max_shard_bytes: int | None = None) -> Path:
    """Write the model as the release's training script saves it (config.json as it writes it,
    weights in `dtype`, sharded with an index above `max_shard_bytes`), each file under a temporary
    name first; the config is written last, so a folder with a config is complete."""
    from safetensors.torch import save

    from dataengine.api import atomic_write_bytes

    if model.cfg.first_frame_everywhere:
        raise InputError(f"{folder}: the model conditions every frame on the first one "
                         "(first_frame_everywhere, the tiny preset's); the release's model conditions frame 0 "
                         "only, so its format cannot hold this model")
    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    state = to_released({k: v.detach().to(dtype or v.dtype).contiguous() for k, v in model.state_dict().items()},
                        model.cfg.latent_channels)
    shards = _shards(state, max_shard_bytes)
    if len(shards) == 1:
        atomic_write_bytes(root / WEIGHTS, save(shards[0], metadata={"format": "pt"}))
    else:
        weight_map = {}
        for i, part in enumerate(shards, 1):
            name = f"diffusion_pytorch_model-{i:05d}-of-{len(shards):05d}.safetensors"
            atomic_write_bytes(root / name, save(part, metadata={"format": "pt"}))
            weight_map.update(dict.fromkeys(part, name))
        size = sum(v.numel() * v.element_size() for v in state.values())
        index = {"metadata": {"total_size": size}, "weight_map": dict(sorted(weight_map.items()))}
        atomic_write_bytes(root / INDEX, json.dumps(index, indent=2).encode())
    atomic_write_bytes(root / "config.json", json.dumps(released_config(model), indent=2, sort_keys=True).encode())
    return root


def _shards(state: dict[str, torch.Tensor], max_bytes: int | None) -> list[dict[str, torch.Tensor]]:
    """Tensors in order, a new shard whenever the next one would pass max_bytes (diffusers' rule)."""
    shards, size = [{}], 0
    for key, value in state.items():
        n = value.numel() * value.element_size()
        if max_bytes is not None and shards[-1] and size + n > max_bytes:
            shards, size = shards + [{}], 0
        shards[-1][key], size = value, size + n
    return shards


def _read_config(root: Path) -> dict:
    try:
        return json.loads((root / "config.json").read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{root / 'config.json'}: not a readable JSON config ({exc})") from None


def read_weights(root: Path) -> dict[str, torch.Tensor]:
    """Every tensor of a diffusers model folder: one file, or the shards its index names."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    state: dict[str, torch.Tensor] = {}
    for f in _weight_files(root):
        try:
            state.update(load_file(str(f)))
        except (SafetensorError, OSError) as exc:
            raise InputError(f"{f}: not a readable safetensors file ({exc})") from None
    return state


def _weight_files(root: Path) -> list[Path]:
    index = root / INDEX
    if index.is_file():
        try:
            names = sorted(set(json.loads(index.read_text())["weight_map"].values()))
        except (OSError, ValueError, KeyError, AttributeError) as exc:
            raise InputError(f"{index}: not a shard index with a weight_map ({exc})") from None
        missing = [n for n in names if not (root / n).is_file()]
        if missing:
            raise InputError(f"{root}: the shard index names missing files {missing[:3]}")
        return [root / n for n in names]
    single = root / WEIGHTS
    if not single.is_file():
        raise InputError(f"{root}: no {WEIGHTS} (or its .index.json)")
    return [single]
