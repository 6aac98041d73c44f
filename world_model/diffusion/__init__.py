"""The RGB-DN video diffusion world model (paper Sec. 4.1-4.2): model.py (the transformer and its
presets), released.py (the released TesserAct checkpoint layout), codec.py (latent codecs),
modalities.py (depth/normal channels for the model and back)."""
