# The FSDP alternative (PyTorch FSDP2, no DeepSpeed needed): one node, 8 GPUs, bf16, full state dict
# on save. For several nodes add --num_machines, --num_processes, --machine_rank and
# --main_process_ip / --main_process_port as in zero3-multinode.yaml.
#   accelerate launch --config_file configs/accelerate/fsdp-8gpu.yaml -m alphaspace.cli train --config configs/paper-1.5b.yaml
compute_environment: LOCAL_MACHINE
distributed_type: FSDP
fsdp_config:
  fsdp_version: 2
  fsdp_auto_wrap_policy: TRANSFORMER_BASED_WRAP
  fsdp_transformer_layer_cls_to_wrap: Qwen2DecoderLayer
  fsdp_reshard_after_forward: true
  fsdp_offload_params: false
  fsdp_cpu_ram_efficient_loading: true
  fsdp_state_dict_type: FULL_STATE_DICT
  fsdp_activation_checkpointing: false
mixed_precision: bf16
downcast_bf16: "no"
num_machines: 1
num_processes: 8
machine_rank: 0
main_training_function: main
rdzv_backend: static
same_network: true
use_cpu: false
