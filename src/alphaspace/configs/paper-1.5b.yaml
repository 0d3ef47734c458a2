# The paper's setup: DeepSeek-R1-Distill-Qwen-1.5B, full fine-tune, lr 1e-4, cosine, warm-up 0.1,
# 16 samples per device, 4096 context, bf16, on the desk encoding (~4k tokens per prompt).
#   alphaspace generate --out data/desk --samples 260000 --encoding desk
#   accelerate launch --config_file configs/accelerate/zero2-8gpu.yaml -m alphaspace.cli train --config configs/paper-1.5b.yaml
model: paper
dataset: data/desk
output_dir: runs/paper-1.5b
add_semantic_tokens: true
max_length: 4096
max_eval_samples: 512
per_device_train_batch_size: 16
per_device_eval_batch_size: 16
gradient_accumulation_steps: 1
learning_rate: 1.0e-4
lr_scheduler_type: cosine
warmup_ratio: 0.1
weight_decay: 0.0
num_train_epochs: 1
bf16: true
gradient_checkpointing: true
use_cpu: false
logging_steps: 10
eval_steps: 500
save_steps: 1000
save_total_limit: 3
dataloader_num_workers: 4
# LoRA instead of the full fine-tune: lora.enabled=true (the semantic tokens' rows stay trainable).
lora:
  enabled: false
  r: 32
  alpha: 64
  dropout: 0.05
