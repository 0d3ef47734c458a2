"""Training: tokenizers (offline and extended), model presets, SFT on TRL, checkpoints."""

import os

# On a CPU shared with other work, OpenMP threads that spin while waiting starve each other (a 2-core
# training step ran 6x slower); passive waiting keeps the speed of an idle machine. Only effective
# before torch is first imported, and only where the user has not chosen otherwise.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
