"""A 4D point-cloud diffusion baseline in the spirit of the paper's 4D Point-E (Table 2): T = 4 world-frame
point clouds of n points each, denoised jointly by one transformer conditioned on the mean of an
image embedding of the first frame and a text embedding of the prompt. Sized for CPU.

clouds.py (training/evaluation clouds from stored depth, K and poses; normalisation), model.py (the
transformer), schedule.py (the noise schedule), train.py (the loop and checkpoints), sample.py
(loading a run and sampling, deterministic per seed).
"""
