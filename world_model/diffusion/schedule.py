"""Noise schedules and objectives, on diffusers' schedulers (DDPM for training; DDIM, DDPM or
CogVideoX's DPM steps for sampling). Three objectives, chosen per preset (docs/world_model.md says why):

- "paper":   epsilon prediction, DDPM, 50 sampling steps (what the paper's text says);
- "release": v-prediction with zero-terminal-SNR betas and trailing timesteps (the released code;
             its 1/(1 - alpha_bar) weighted x0 loss equals the plain v loss);
- "residual": for the CPU presets: the model predicts the clean *change from the first frame*
             (x0 = z - z_first, sample prediction) and its output layers start at zero, so an
             untrained model already predicts "nothing moves": copying the first frame, the
             strongest simple baseline, is where training starts instead of where it must get to.

Samplers: "dpm" (the release's `CogVideoXDPMScheduler`, with CogVideoX-5b-I2V's scheduler config:
RELEASE_DPM), "ddim", "ddpm". Each objective has its default (SAMPLERS): the "release" objective
samples as released (DPM, and sample.py's release guidance), the others as before.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

OBJECTIVES = {
    "paper": dict(prediction_type="epsilon", rescale_betas_zero_snr=False, timestep_spacing="leading"),
    "release": dict(prediction_type="v_prediction", rescale_betas_zero_snr=True, timestep_spacing="trailing"),
    "residual": dict(prediction_type="sample", rescale_betas_zero_snr=True, timestep_spacing="trailing"),
}


# CogVideoX-5b-I2V's scheduler/scheduler_config.json, which the release's inference turns into a
# CogVideoXDPMScheduler (inference/inference_rgbdn_sft.py: `CogVideoXDPMScheduler.from_config`)
RELEASE_DPM = dict(num_train_timesteps=1000, beta_start=0.00085, beta_end=0.012, beta_schedule="scaled_linear",
                   clip_sample=False, clip_sample_range=1.0, sample_max_value=1.0, set_alpha_to_one=True,
                   steps_offset=0, prediction_type="v_prediction", rescale_betas_zero_snr=True,
                   snr_shift_scale=1.0, timestep_spacing="trailing")
SAMPLERS = {"paper": "ddpm", "release": "dpm", "residual": "ddim"}


@dataclass(frozen=True)
class Schedule:
    objective: str = "residual"
    train_steps: int = 1000
    sample_steps: int = 50
    sampler: str | None = None      # "dpm", "ddim" or "ddpm"; None: the objective's (SAMPLERS)

    def __post_init__(self):
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        if self.sampler is None:
            object.__setattr__(self, "sampler", SAMPLERS[self.objective])
        if self.sampler not in ("dpm", "ddim", "ddpm"):
            raise ValueError(f"sampler must be dpm, ddim or ddpm, got {self.sampler!r}")
        if self.sampler == "dpm" and self.objective != "release":
            raise ValueError("the dpm sampler is the release's: it goes with the release objective")

    @property
    def residual(self) -> bool:
        return self.objective == "residual"

    @property
    def as_released(self) -> bool:
        """Sampling as the release's pipeline does: the unconditional text is the text encoder's
        embedding of the empty prompt and the given first frame is not guided (sample.py)."""
        return self.objective == "release"

    def scheduler(self, kind: str = "ddim"):
        from diffusers import CogVideoXDPMScheduler, DDIMScheduler, DDPMScheduler

        if kind == "dpm":
            return CogVideoXDPMScheduler(**RELEASE_DPM)
        cls = DDPMScheduler if (kind == "ddpm" or self.objective == "paper") else DDIMScheduler
        opts = dict(num_train_timesteps=self.train_steps, beta_schedule="scaled_linear",
                    beta_start=0.00085, beta_end=0.012, clip_sample=False, **OBJECTIVES[self.objective])
        if cls is DDIMScheduler:
            opts["set_alpha_to_one"] = True
        return cls(**opts)

    def noisy(self, sched, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        return sched.add_noise(x0, noise, t)

    def target(self, sched, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        kind = OBJECTIVES[self.objective]["prediction_type"]
        if kind == "epsilon":
            return noise
        if kind == "v_prediction":
            return sched.get_velocity(x0, noise, t)
        return x0
