# A bigger random Qwen2 (`small`, ~12M parameters) for a workstation or one GPU; same data as cpu-tiny.
#   alphaspace train --config configs/small.yaml
model: small
dataset: data/compact
output_dir: runs/small
tokenizer_vocab_size: 2048
max_length: 1024
per_device_train_batch_size: 32
learning_rate: 1.0e-3
lr_scheduler_type: cosine
warmup_ratio: 0.05
num_train_epochs: 2
logging_steps: 20
eval_steps: 500
save_steps: 1000
use_cpu: false
bf16: false
