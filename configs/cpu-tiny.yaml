# The CPU preset: a random Qwen2 `tiny` model learning the compact encoding on 2 cores in ~15 minutes.
#   alphaspace generate --out data/compact --samples 120000 --encoding compact --profile default
#   alphaspace train --config configs/cpu-tiny.yaml
model: tiny
dataset: data/compact
output_dir: runs/cpu-tiny
tokenizer_vocab_size: 1024
max_length: 512
max_eval_samples: 256
per_device_train_batch_size: 32
learning_rate: 3.0e-3
lr_scheduler_type: cosine
warmup_ratio: 0.05
weight_decay: 0.0
num_train_epochs: 1
max_minutes: 15
logging_steps: 20
eval_steps: 200
save_steps: 200
use_cpu: true
bf16: false
gradient_checkpointing: false
