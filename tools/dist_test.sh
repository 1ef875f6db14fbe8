#!/usr/bin/env bash
# Distributed testing through torchrun (mmengine's pytorch launcher).
#   bash tools/dist_test.sh CONFIG CHECKPOINT GPUS [test.py options]
# On a machine without GPUs the processes use the gloo backend on the CPU.
set -euo pipefail
CONFIG=$1
CHECKPOINT=$2
GPUS=$3
NNODES=${NNODES:-1}
NODE_RANK=${NODE_RANK:-0}
PORT=${PORT:-29500}
MASTER_ADDR=${MASTER_ADDR:-127.0.0.1}
root=$(cd "$(dirname "$0")/.." && pwd)
python=${PYTHON:-python}
[ -x "$root/.venv/bin/python" ] && [ -z "${PYTHON:-}" ] && python="$root/.venv/bin/python"

exec "$python" -m torch.distributed.run \
    --nnodes="$NNODES" --node_rank="$NODE_RANK" --master_addr="$MASTER_ADDR" \
    --nproc_per_node="$GPUS" --master_port="$PORT" \
    "$root/tools/test.py" "$CONFIG" "$CHECKPOINT" --launcher pytorch "${@:4}"
