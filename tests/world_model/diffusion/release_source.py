"""The released TesserAct code, loaded for tests from its git mirror into a temporary folder at
test time (never copied into this repository): `load_release(tmp, modules)` -> {name: module}.

Two shims for running it on the diffusers here, both in what the release never reaches at
inference: its embeddings.py calls torch.from_numpy on get_3d_sincos_pos_embed's result, a Tensor
since diffusers 0.32 (the positions are built, then deleted before use, as the release does); and
`retrieve_latents` is made to take the VAE posterior's mode (the release samples it with the
pipeline's generator, which would shift the noise stream; a test's first-frame latents are then
the same on both sides).
"""

from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

MIRROR = Path("/work/.mirror/CloudEngineHub+TesserAct/repo")
PACKAGE = "release_tesseract"


def available() -> bool:
    return (MIRROR / "HEAD").exists()


def load_release(tmp: Path, modules=("embeddings", "tesseract_model")) -> dict:
    pkg = Path(tmp) / PACKAGE
    pkg.mkdir(parents=True, exist_ok=True)
    for name in modules:
        src = subprocess.run(["git", "-C", str(MIRROR), "show", f"HEAD:tesseract/modules/{name}.py"],
                             capture_output=True, text=True, check=True).stdout
        (pkg / f"{name}.py").write_text(src)
    (pkg / "__init__.py").write_text("")
    sys.path.insert(0, str(pkg.parent))
    import diffusers.models.embeddings as stock

    loaded = {}
    for name in modules:
        loaded[name] = importlib.import_module(f"{PACKAGE}.{name}")
        if name == "embeddings":
            loaded[name].get_3d_sincos_pos_embed = lambda *a, **k: stock.get_3d_sincos_pos_embed(*a, **k).numpy()
        if name == "tesseract_pipeline":
            loaded[name].retrieve_latents = lambda enc, generator=None, sample_mode="sample": enc.latent_dist.mode()
    return loaded


def unload_release(tmp: Path) -> None:
    sys.path.remove(str(Path(tmp)))
    for name in [m for m in sys.modules if m.startswith(PACKAGE)]:
        del sys.modules[name]
