"""World-model code that more than one package uses, so that no package imports another's parts
for it: text.py (the paper's prompt, the MiniLM and T5 text encoders: diffusion, policy, Point-E,
Table 3) · metrics.py (depth, normal and point-cloud metrics and the one PSNR: reconstruction,
evaluation, the diffusion model's moving-pixel scores, policies).
"""
