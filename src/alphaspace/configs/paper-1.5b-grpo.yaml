# GRPO of the paper's 1.5B SFT checkpoint on GPUs: TRL's vLLM generation colocated with training
# (vLLM takes no grammar from TRL here: answers that do not parse score 0 on every term), bf16,
# accelerate for several GPUs. Correct code and settings; not run on this project's CPU machines.
#   accelerate launch --config_file configs/accelerate/zero2-8gpu.yaml -m alphaspace.cli rl --config configs/paper-1.5b-grpo.yaml
checkpoint: runs/paper-1.5b
dataset: data/desk
output_dir: runs/paper-1.5b-grpo
max_train_samples: 0
num_generations: 8
per_device_train_batch_size: 8
gradient_accumulation_steps: 4
max_steps: 1000
learning_rate: 1.0e-6
lr_scheduler_type: constant
beta: 0.0
loss_type: dapo
temperature: 1.0
max_completion_length: 1024
rewards:
  success: 1.0
  valid: 0.1
  grasped: 0.1
  lifted: 0.1
  placed: 0.1
physics_fraction: 0.1
reward_workers: 16
reward_timeout: 300
grammar: none
use_vllm: true
vllm_mode: colocate
use_cpu: false
bf16: true
gradient_checkpointing: true
logging_steps: 5
save_steps: 200
seed: 0
# LoRA instead of the full fine-tune (the predecessor AlphaMaze used r 32):
lora:
  enabled: false
  r: 32
  alpha: 64
