# Several nodes of 8 GPUs, DeepSpeed ZeRO stage 3 (parameters sharded too), bf16. Here 2 nodes = 16
# processes; run the same command on every node with its own --machine_rank:
#   accelerate launch --config_file configs/accelerate/zero3-multinode.yaml \
#     --num_machines 2 --num_processes 16 --machine_rank $RANK \
#     --main_process_ip $MASTER_ADDR --main_process_port 29500 \
#     -m alphaspace.cli train --config configs/paper-1.5b.yaml
compute_environment: LOCAL_MACHINE
distributed_type: DEEPSPEED
deepspeed_config:
  zero_stage: 3
  offload_optimizer_device: none
  offload_param_device: none
  zero3_init_flag: true
  zero3_save_16bit_model: true
  deepspeed_multinode_launcher: standard
mixed_precision: bf16
downcast_bf16: "no"
num_machines: 2
num_processes: 16
machine_rank: 0
main_process_ip: 127.0.0.1
main_process_port: 29500
main_training_function: main
rdzv_backend: c10d
same_network: true
use_cpu: false
