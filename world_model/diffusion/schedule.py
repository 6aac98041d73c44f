"""Noise schedules and objectives, on diffusers' schedulers (DDPM for training; DDIM, DDPM or
CogVideoX's DPM steps for sampling). Three objectives, chosen per preset (docs/world_model.md says why):

- "paper":   epsilon prediction, DDPM, 50 sampling steps (what the paper's text says);
- "release": v-prediction with zero-terminal-SNR betas and trailing timesteps (the released code;
             its 1/(1 - alpha_bar) weighted x0 loss equals the plain v loss);
- "residual": for the CPU presets: the model predicts the clean *change from the first frame*
             (x0 = z - z_first, sample prediction) and its output layers start at zero, so an
             untrained model already predicts "nothing moves": copying the first frame, the
             strongest simple baseline, is where training starts instead of where it must get to.

Each objective is an `Objective` that owns its behaviour; trainers and samplers call a `Schedule`'s
methods (training target, what the model denoises, the scheduler, the guidance rule, the
unconditional text) and never test an objective's name. Samplers: "dpm" (the release's
`CogVideoXDPMScheduler`, with CogVideoX-5b-I2V's scheduler config: RELEASE_DPM), "ddim", "ddpm";
each objective has its default: the "release" objective samples as released (DPM, the release's
guidance, the empty prompt's embedding as "without text"), the others as before.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch

from . import guidance


@dataclass(frozen=True)
class Objective:
    """One training objective and how its models sample."""
    prediction_type: str            # diffusers': "epsilon", "v_prediction" or "sample"
    rescale_betas_zero_snr: bool
    timestep_spacing: str
    sampler: str                    # the default sampler
    schedulers: dict                # sampler -> diffusers scheduler class name
    guide: Callable                 # the guidance rule (guidance.py)
    from_first: bool = False        # denoises the change from the first frame; outputs start at zero
    guidance: tuple[float, float] = (7.5, 1.5)   # default (text, image) scales; (1, 1): one pass
    empty_prompt_uncond: bool = False   # "without text" is the empty prompt's embedding (else zeros)

    def scheduler_options(self) -> dict:
        return dict(prediction_type=self.prediction_type, rescale_betas_zero_snr=self.rescale_betas_zero_snr,
                    timestep_spacing=self.timestep_spacing)


_STOCK = {"ddim": "DDIMScheduler", "ddpm": "DDPMScheduler"}
OBJECTIVES = {
    "paper": Objective("epsilon", False, "leading", "ddpm", {"ddim": "DDPMScheduler", "ddpm": "DDPMScheduler"},
                       guidance.every_frame),
    "release": Objective("v_prediction", True, "trailing", "dpm", {**_STOCK, "dpm": "CogVideoXDPMScheduler"},
                         guidance.as_released, empty_prompt_uncond=True),
    # unguided by default: with the released scales the CPU presets' samples fall below copying the
    # first frame (docs/design/cpu_presets.md)
    "residual": Objective("sample", True, "trailing", "ddim", _STOCK, guidance.every_frame, from_first=True,
                          guidance=(1.0, 1.0)),
}


# CogVideoX-5b-I2V's scheduler/scheduler_config.json, which the release's inference turns into a
# CogVideoXDPMScheduler (inference/inference_rgbdn_sft.py: `CogVideoXDPMScheduler.from_config`)
RELEASE_DPM = dict(num_train_timesteps=1000, beta_start=0.00085, beta_end=0.012, beta_schedule="scaled_linear",
                   clip_sample=False, clip_sample_range=1.0, sample_max_value=1.0, set_alpha_to_one=True,
                   steps_offset=0, prediction_type="v_prediction", rescale_betas_zero_snr=True,
                   snr_shift_scale=1.0, timestep_spacing="trailing")


@dataclass(frozen=True)
class Schedule:
    objective: str = "residual"
    train_steps: int = 1000
    sample_steps: int = 50
    sampler: str | None = None      # "dpm", "ddim" or "ddpm"; None: the objective's

    def __post_init__(self):
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        if self.sampler is None:
            object.__setattr__(self, "sampler", self.rules.sampler)
        if self.sampler not in ("dpm", "ddim", "ddpm"):
            raise ValueError(f"sampler must be dpm, ddim or ddpm, got {self.sampler!r}")
        if self.sampler not in self.rules.schedulers:
            raise ValueError(f"the {self.sampler} sampler is the release's: it goes with the release objective")

    @property
    def rules(self) -> Objective:
        return OBJECTIVES[self.objective]

    @property
    def as_released(self) -> bool:
        """Sampling as the release's pipeline does: the unconditional text is the text encoder's
        embedding of the empty prompt and the given first frame is not guided (guidance.py)."""
        return self.rules.guide is guidance.as_released

    # -- training ------------------------------------------------------------------------------
    def prepare_model(self, model) -> None:
        """A new model's start: zero outputs (no change from the first frame) where the objective
        denoises the change from the first frame."""
        if self.rules.from_first:
            model.zero_output()

    def clean(self, z: torch.Tensor, first: torch.Tensor) -> torch.Tensor:
        """What the model denoises, from latents z [B, F, 3C, h, w] and first-frame latents."""
        return z - first if self.rules.from_first else z

    def latents(self, x: torch.Tensor, first: torch.Tensor) -> torch.Tensor:
        """Back from what the model denoises to latents (the inverse of `clean`)."""
        return x + first if self.rules.from_first else x

    def training_scheduler(self):
        return self.scheduler("ddpm")

    def noisy(self, sched, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        return sched.add_noise(x0, noise, t)

    def target(self, sched, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        kind = self.rules.prediction_type
        if kind == "epsilon":
            return noise
        if kind == "v_prediction":
            return sched.get_velocity(x0, noise, t)
        return x0

    # -- sampling ------------------------------------------------------------------------------
    def scheduler(self, kind: str = "ddim"):
        import diffusers

        if kind == "dpm":
            return diffusers.CogVideoXDPMScheduler(**RELEASE_DPM)
        cls = getattr(diffusers, self.rules.schedulers[kind])
        opts = dict(num_train_timesteps=self.train_steps, beta_schedule="scaled_linear",
                    beta_start=0.00085, beta_end=0.012, clip_sample=False, **self.rules.scheduler_options())
        if cls is diffusers.DDIMScheduler:
            opts["set_alpha_to_one"] = True
        return cls(**opts)

    def sampling_scheduler(self, steps: int | None = None):
        sched = self.scheduler(self.sampler)
        sched.set_timesteps(steps or self.sample_steps)
        return sched

    def step(self, sched, pred: torch.Tensor, i: int, x: torch.Tensor, old_x0, gen: torch.Generator):
        """One sampling step at sched.timesteps[i]: (next x, this step's x0 estimate or None)."""
        t = sched.timesteps[i]
        if self.sampler == "dpm":   # the release's call: (output, old x0, t, t before, sample)
            return sched.step(pred, old_x0, t, sched.timesteps[i - 1] if i > 0 else None, x, generator=gen,
                              return_dict=False)
        return sched.step(pred, t, x, generator=gen).prev_sample, None

    def guide(self, model, x, cond, text, no_text, t, g: guidance.Guidance) -> torch.Tensor:
        return self.rules.guide(model, x, cond, text, no_text, t, g)

    @property
    def default_guidance(self) -> guidance.Guidance:
        """The scales a sampler uses when none are given: the release's 7.5 and 1.5, none for the
        residual objective."""
        return guidance.Guidance(*self.rules.guidance)

    def unconditional_text(self, text_encoder, n: int) -> torch.Tensor | None:
        """The "without text" embedding guidance uses: the empty prompt's (as released) or None
        (zeros: what zeroed-text dropout trained)."""
        return text_encoder.unconditional(n) if self.rules.empty_prompt_uncond else None
