"""Several training processes (`torchrun`): DDP, or FSDP (FSDP2's `fully_shard`) for models
whose weights, gradients and optimizer state do not fit one device each.

Both keep one rule that makes a run's losses independent of the number of ranks: every rank
prepares the whole global batch with the same generator and trains on its slice; the loss is
scaled by the world size so that the ranks' gradient average is the global batch's gradient.

Checkpoints are always full (unsharded) tensors with the same names as a single-process run's, so
a run saved with FSDP on N ranks resumes on M ranks, with DDP or in one process, and `generate`
loads it as any other. Gathering is collective: every rank calls `full_*`, rank 0 writes.
"""

from __future__ import annotations

import os

import torch

PARALLEL = ("ddp", "fsdp")


def init_distributed() -> tuple[int, int]:
    """(rank, world size): from torchrun's environment (gloo on CPU, nccl on CUDA), else (0, 1)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return 0, 1
    import torch.distributed as dist

    if not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    return dist.get_rank(), dist.get_world_size()


def wrap(model: torch.nn.Module, parallel: str, world: int) -> torch.nn.Module:
    """The module to call in the training step: the model itself (one process), DDP, or the model
    sharded in place by FSDP (each transformer block its own unit, then the rest)."""
    if parallel not in PARALLEL:
        raise ValueError(f"parallel must be one of {PARALLEL}, got {parallel!r}")
    if world <= 1:
        return model
    if parallel == "ddp":
        from torch.nn.parallel import DistributedDataParallel

        return DistributedDataParallel(model)
    from torch.distributed.fsdp import fully_shard

    for block in model.transformer.transformer_blocks:
        fully_shard(block)
    fully_shard(model)
    return model


def is_sharded(model: torch.nn.Module) -> bool:
    return any(_is_dtensor(p) for p in model.parameters())


def full_model_state(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    """The model's state dict as full CPU tensors (collective when sharded)."""
    if not is_sharded(model):
        return model.state_dict()
    from torch.distributed.checkpoint.state_dict import StateDictOptions, get_model_state_dict

    return get_model_state_dict(model, options=StateDictOptions(full_state_dict=True, cpu_offload=True))


def load_model_state(model: torch.nn.Module, state: dict[str, torch.Tensor]) -> None:
    """Load full tensors into the model (each rank keeps its shards when sharded)."""
    if not is_sharded(model):
        model.load_state_dict(state)
        return
    from torch.distributed.checkpoint.state_dict import StateDictOptions, set_model_state_dict

    set_model_state_dict(model, state, options=StateDictOptions(full_state_dict=True))


def full_tensors(tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Sharded tensors (the EMA of a sharded model) gathered to full CPU tensors (collective)."""
    return {k: (v.full_tensor() if _is_dtensor(v) else v).detach().cpu() for k, v in tensors.items()}


def shard_like(full: dict[str, torch.Tensor], reference: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Full tensors laid out as `reference`'s (this rank's shards where those are sharded)."""
    from torch.distributed.tensor import distribute_tensor

    out = {}
    for k, ref in reference.items():
        value = full[k].to(ref.device, ref.dtype)
        out[k] = distribute_tensor(value, ref.device_mesh, ref.placements) if _is_dtensor(ref) else value
    return out


def full_optimizer_state(model: torch.nn.Module, opt: torch.optim.Optimizer) -> dict:
    """The optimizer's state dict with full tensors keyed by parameter names (not indices), the same
    with or without sharding (collective when sharded)."""
    from torch.distributed.checkpoint.state_dict import StateDictOptions, get_optimizer_state_dict

    options = StateDictOptions(full_state_dict=True, cpu_offload=is_sharded(model))
    return get_optimizer_state_dict(model, opt, options=options)


def load_optimizer_state(model: torch.nn.Module, opt: torch.optim.Optimizer, state: dict) -> None:
    from torch.distributed.checkpoint.state_dict import StateDictOptions, set_optimizer_state_dict

    options = StateDictOptions(full_state_dict=True) if is_sharded(model) else None
    set_optimizer_state_dict(model, opt, optim_state_dict=state, options=options)


def sum_over_ranks(x: torch.Tensor, world: int) -> torch.Tensor:
    if world > 1:
        import torch.distributed as dist

        x = x.clone()
        dist.all_reduce(x)
    return x


def any_rank(flag: bool, world: int) -> bool:
    return bool(sum_over_ranks(torch.tensor([float(flag)]), world)[0] > 0)


def _is_dtensor(x) -> bool:
    from torch.distributed.tensor import DTensor

    return isinstance(x, DTensor)
