"""Point-E's noise schedule: the cosine ("squaredcos_cap_v2") schedule of Nichol & Dhariwal over 1,000
training steps with epsilon prediction, on diffusers' DDPM scheduler for training and DDIM for sampling
(deterministic: eta = 0, so one seed gives one sample)."""

from __future__ import annotations

TRAIN_STEPS = 1000
SAMPLE_STEPS = 50


def _opts() -> dict:
    return dict(num_train_timesteps=TRAIN_STEPS, beta_schedule="squaredcos_cap_v2", clip_sample=False,
                prediction_type="epsilon")


def train_scheduler():
    from diffusers import DDPMScheduler

    return DDPMScheduler(**_opts())


def sample_scheduler(steps: int = SAMPLE_STEPS):
    from diffusers import DDIMScheduler

    sched = DDIMScheduler(**_opts(), set_alpha_to_one=True)
    sched.set_timesteps(steps)
    return sched
