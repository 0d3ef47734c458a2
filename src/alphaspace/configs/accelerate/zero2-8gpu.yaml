# One node, 8 GPUs, DeepSpeed ZeRO stage 2 (optimizer states and gradients sharded), bf16.
#   pip install -e ".[deepspeed]"
#   accelerate launch --config_file configs/accelerate/zero2-8gpu.yaml -m alphaspace.cli train --config configs/paper-1.5b.yaml
compute_environment: LOCAL_MACHINE
distributed_type: DEEPSPEED
deepspeed_config:
  zero_stage: 2
  offload_optimizer_device: none
  offload_param_device: none
  zero3_init_flag: false
  deepspeed_multinode_launcher: standard
mixed_precision: bf16
downcast_bf16: "no"
num_machines: 1
num_processes: 8
machine_rank: 0
main_training_function: main
rdzv_backend: static
same_network: true
use_cpu: false
