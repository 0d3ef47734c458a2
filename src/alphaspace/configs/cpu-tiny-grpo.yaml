# GRPO on the CPU from the demo's checkpoint, rewarded by the kinematic checker (and physics on a
# share), sampling under the grounded answer grammar with our decoder:
#   alphaspace rl --config configs/cpu-tiny-grpo.yaml
#   alphaspace rl --config configs/cpu-tiny-grpo.yaml --smoke     # 2 steps on 16 prompts (CI)
checkpoint: demo-output/model
dataset: demo-output/dataset
output_dir: runs/cpu-tiny-grpo
max_train_samples: 4000
num_generations: 8
per_device_train_batch_size: 16
max_steps: 200
learning_rate: 2.0e-5
lr_scheduler_type: constant
beta: 0.0
loss_type: dapo
temperature: 1.0
max_completion_length: 1100
rewards:
  success: 1.0
  valid: 0.1
  grasped: 0.1
  lifted: 0.1
  placed: 0.1
physics_fraction: 0.05
reward_workers: 2
reward_timeout: 120
grammar: grounded
mask_forced_tokens: true  # the loss covers the tokens the model chose, not those the grammar forced
use_cpu: true
bf16: false
gradient_checkpointing: false
torch_threads: 2
logging_steps: 1
save_steps: 50
seed: 0
