"""The public surface of dataengine for the code built on it (world_model, scripts): every name
here keeps its meaning across changes inside dataengine; anything else in the package may move
(plug-ins implement the interfaces docs/estimators.md and docs/recipes.md describe).
docs/api.md is the reference; tests/test_imports.py keeps world_model to these names and to
`dataengine.__all__` (`open_dataset`).

Names are imported on first use (PEP 562), as `dataengine.open_dataset` is: `from dataengine.api
import InputError` imports dataengine/errors.py alone, not torch, pybullet or gymnasium.
"""

from __future__ import annotations

import importlib

# concern -> {module: the names it gives the surface}; a module's own name among them is the
# module itself (all of dataengine/geometry.py, pure camera geometry, and of the given-geometry
# readers is public). docs/api.md follows this grouping.
SURFACE: dict[str, dict[str, tuple[str, ...]]] = {
    "errors": {"dataengine.errors": ("DataEngineError", "InputError")},
    "datasets": {"dataengine.loader": ("open_dataset",), "dataengine.mixture": ("open_mixture",)},
    "writing datasets": {
        "dataengine.episode": ("Episode", "CameraClip"),
        "dataengine.episode_writer": ("write_episodes",),
        "dataengine.sources.rgbdn_video": ("write_tesseract_episode",),
        "dataengine.codecs": ("encode_npy", "encode_h264"),
    },
    "sources, tasks and environments": {
        "dataengine.sources": ("make_source",),
        "dataengine.sources.pybullet": ("PyBulletSource",),
        "dataengine.sources.pybullet.tasks": ("TASKS",),
        "dataengine.sources.pybullet.cameras": ("CAMERA_NAMES",),
        "dataengine.sources.pybullet.perturb": ("PERTURB_FACTORS",),
        "dataengine.envs": ("ENV_IDS",),
    },
    "estimators": {
        "dataengine.estimators": ("make_estimator",),
        "dataengine.estimators.temporal": ("align_windows", "normalise_clip"),
    },
    "geometry and images": {
        "dataengine.geometry": ("geometry", "backproject", "project", "transform_points", "depth_to_normals",
                                "normals_to_opengl", "normals_from_opengl", "intrinsics_from_fov",
                                "scale_intrinsics"),
        "dataengine.sources.given_geometry": ("given_geometry",),
        "dataengine.image_header": ("read_image",),
        "dataengine.colour": ("normals_to_rgb",),
        "dataengine.limits": ("MAX_FRAMES", "MAX_IMAGE_SIDE"),
    },
    "run folders and checkpoints": {
        "dataengine.models.checkpoint": ("LATEST", "MAX_STATE_BYTES", "save_checkpoint", "load_checkpoint",
                                         "latest_checkpoint", "checkpoint_folders", "step_of",
                                         "read_config", "read_json", "remove_temporaries"),
        "dataengine.models.run_lock": ("RunLock",),
        "dataengine.models.safetensors_header": ("TensorEntry", "entries_of"),
    },
    "typed configs": {"dataengine.models.typed_config": ("Strict", "Finite", "SafeName", "validate")},
    "weights, devices and seeds": {
        "dataengine.models.weights": ("check_folder", "folder_identity"),
        "dataengine.models.device": ("resolve_device",),
        "dataengine.models.seeding": ("seed_everything",),
    },
    "atomic writes": {"dataengine.shards": ("atomic_write_bytes", "fsync_dir")},
}


def _home() -> dict[str, tuple[str, str | None]]:
    """public name -> (module, attribute; None for the module itself)."""
    home = {}
    for modules in SURFACE.values():
        for module, names in modules.items():
            for name in names:
                assert name not in home, f"{name} is on the surface twice"
                home[name] = (module, None if name == module.rpartition(".")[2] else name)
    return home


_HOME = _home()
__all__ = sorted(_HOME)


def __getattr__(name: str):
    if name not in _HOME:
        raise AttributeError(f"module 'dataengine.api' has no attribute {name!r} "
                             "(docs/api.md lists the public names)")
    module, attribute = _HOME[name]
    found = importlib.import_module(module)
    # looked up each time, not cached here: the home module's attribute stays the one truth
    return found if attribute is None else getattr(found, attribute)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
