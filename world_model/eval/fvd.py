"""FVD (Fréchet Video Distance, Unterthiner et al.) with I3D weights from a local file.

    world-model evaluate RUN DATA --table 2 --i3d PATH ...

Features: the Kinetics-400 I3D's logits (i3d.py), as the original FVD and its PyTorch ports use,
of each video resized to 224 x 224 (bilinear) and scaled to [-1, 1]; videos shorter than 16 frames
are stretched to 16 by repeating frames (nearest index; the network needs >= 9 frames, FVD is
defined on 16). FVD between two sets = the Fréchet distance of Gaussians fitted to their features:
|mu_a - mu_b|^2 + tr(S_a + S_b - 2 (S_a S_b)^(1/2)) (scipy's sqrtm). Identical sets give 0.
With few videos the covariances are rank-deficient and FVD is biased upwards: compare methods on
the same clips, never against the paper's numbers.

Weights that load (`load_i3d`): a PyTorch state dict in pytorch-i3d's `InceptionI3d` layout, as
`torch.save` (.pt / .pth, optionally under a "state_dict" key, "module." prefixes stripped) or
.safetensors: pytorch-i3d's `rgb_imagenet.pt` (400 classes), TATS's `i3d_pretrained_400.pt`;
the logits size and channel width are read from the file. Not loaded: TorchScript archives
(StyleGAN-V's `i3d_torchscript.pt`) and TensorFlow Hub modules; they are refused by name.
"""

from __future__ import annotations

import warnings
import zipfile
from pathlib import Path

import numpy as np
import torch

from dataengine.api import InputError

from .i3d import InceptionI3d

SIZE = 224
MIN_FRAMES = 16
BATCH = 4
SKIPPED = "skipped: no --i3d weights given (FVD needs a local Kinetics-400 I3D state dict; nothing is downloaded)"


def load_i3d(path: str | Path, device: str = "cpu") -> InceptionI3d:
    """The I3D network of a local state dict (see the module docstring for the layouts)."""
    state = _read_state(Path(path))
    try:
        num_classes = state["logits.conv3d.weight"].shape[0]
        width = state["Conv3d_1a_7x7.conv3d.weight"].shape[0] / 64
    except KeyError as exc:
        raise InputError(f"{path}: not an InceptionI3d state dict (no {exc.args[0]!r}; expected pytorch-i3d's "
                         "module names, e.g. rgb_imagenet.pt or i3d_pretrained_400.pt)") from None
    net = InceptionI3d(num_classes, width)
    try:
        net.load_state_dict(state)
    except RuntimeError as exc:
        raise InputError(f"{path}: the I3D state dict does not match the architecture: {exc}") from None
    return net.eval().to(device)


def _read_state(path: Path) -> dict:
    if not path.is_file():
        raise InputError(f"--i3d {path}: no such file")
    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        return load_file(str(path))
    if zipfile.is_zipfile(path) and any(n.endswith("constants.pkl") for n in zipfile.ZipFile(path).namelist()):
        raise InputError(f"{path}: a TorchScript archive (e.g. StyleGAN-V's i3d_torchscript.pt); give a state dict "
                         "in pytorch-i3d's layout (rgb_imagenet.pt, i3d_pretrained_400.pt)")
    try:
        state = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:  # unpickling refused, truncated file, not a torch file
        raise InputError(f"{path}: cannot read an I3D state dict ({exc})") from None
    if isinstance(state, dict) and isinstance(state.get("state_dict"), dict):
        state = state["state_dict"]
    if not isinstance(state, dict):
        raise InputError(f"{path}: expected a state dict, got {type(state).__name__}")
    return {k.removeprefix("module."): v for k, v in state.items()}


def preprocess(video: np.ndarray) -> torch.Tensor:
    """uint8 [T, H, W, 3] -> [3, T', 224, 224] in [-1, 1], T' = max(T, 16)."""
    if video.ndim != 4 or video.shape[-1] != 3:
        raise ValueError(f"video must be [T, H, W, 3], got {video.shape}")
    T = video.shape[0]
    if T < MIN_FRAMES:
        video = video[np.round(np.linspace(0, T - 1, MIN_FRAMES)).astype(int)]
    x = torch.from_numpy(np.ascontiguousarray(video)).permute(0, 3, 1, 2).float()
    x = torch.nn.functional.interpolate(x, size=(SIZE, SIZE), mode="bilinear", align_corners=False)
    return (x / 127.5 - 1).permute(1, 0, 2, 3)


@torch.no_grad()
def features(net: InceptionI3d, videos: list[np.ndarray]) -> np.ndarray:
    """[N, num_classes] I3D logits of uint8 videos (same frame count within a batch)."""
    device = next(net.parameters()).device
    out = []
    for i in range(0, len(videos), BATCH):
        batch = torch.stack([preprocess(v) for v in videos[i:i + BATCH]]).to(device)
        out.append(net(batch).double().cpu().numpy())
    return np.concatenate(out) if out else np.zeros((0, net.num_classes))


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Fréchet distance between Gaussians fitted to feature sets a [N, D] and b [M, D] (N, M >= 2)."""
    from scipy import linalg

    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1] or min(len(a), len(b)) < 2:
        raise ValueError(f"need two [N>=2, D] feature sets of one D, got {a.shape} and {b.shape}")
    mu_a, mu_b = a.mean(0), b.mean(0)
    s_a, s_b = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    with warnings.catch_warnings():   # fewer videos than features: singular, expected (docstring)
        warnings.simplefilter("ignore", linalg.LinAlgWarning)
        covmean = linalg.sqrtm(s_a @ s_b)
        if not np.isfinite(covmean).all():   # nudge both, as pytorch-fid does
            eps = np.eye(len(s_a)) * 1e-6
            covmean = linalg.sqrtm((s_a + eps) @ (s_b + eps))
    covmean = np.real(covmean)
    return float(max(np.sum((mu_a - mu_b) ** 2) + np.trace(s_a) + np.trace(s_b) - 2 * np.trace(covmean), 0.0))


class FVDSet:
    """Collects I3D features of the true clips and of each method's videos; `scores()` gives each
    method's FVD against the true clips (a reason string where it cannot be computed)."""

    def __init__(self, i3d: str | Path | None):
        self.path = None if i3d is None else str(i3d)
        self.net = None if i3d is None else load_i3d(i3d)
        self.feats: dict[str, list[np.ndarray]] = {}

    def add(self, method: str, video: np.ndarray) -> None:
        if self.net is not None:
            self.feats.setdefault(method, []).append(features(self.net, [video])[0])

    def scores(self, truth: str = "truth") -> dict:
        if self.net is None:
            return {"status": SKIPPED}
        real = np.stack(self.feats.get(truth, []))
        out: dict = {"status": f"computed with {Path(self.path).name}", "videos": len(real)}
        for method, f in self.feats.items():
            if method == truth:
                continue
            out[method] = frechet_distance(np.stack(f), real) if min(len(f), len(real)) >= 2 \
                else "skipped: fewer than 2 videos"
        return out


def summary_line(scores: dict) -> str:
    """One line: each method's FVD against the true clips, or why FVD was skipped."""
    if "videos" not in scores:
        return f"FVD {scores['status']}"
    vals = ", ".join(f"{m} {v:.1f}" if isinstance(v, float) else f"{m} {v}" for m, v in scores.items()
                     if m not in ("status", "videos"))
    return f"FVD ({scores['status']}, against {scores['videos']} true clips): {vals}"
