"""Training: tokenizers (offline and extended), model presets, SFT on TRL, checkpoints.

A training process should start with ``alphaspace.runtime.configure_process()`` (the CLI does):
OpenMP threads that spin while waiting starve each other on a shared CPU.
"""
