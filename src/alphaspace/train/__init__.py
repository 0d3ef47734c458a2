"""Training: tokenizers (offline and extended), model presets, SFT on TRL, checkpoints."""
