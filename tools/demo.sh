#!/usr/bin/env bash
# `make demo`: the whole product on the synthetic world, on a CPU.
#   synthetic nuScenes-format world -> info files -> train -> evaluate
# Each step is skipped when its output is already there.
set -euo pipefail
cd "$(dirname "$0")/.."
py=.venv/bin/python
data=${DEMO_DATA:-data/nuscenes-synthetic}
config=${DEMO_CONFIG:-configs/bevscope_bevformer_synthetic.py}
work=${DEMO_WORK_DIR:-work_dirs/demo}

if [ ! -f "$data/v1.0-mini/scene.json" ]; then
    "$py" tools/create_synthetic_nuscenes.py --out "$data"
fi
if [ ! -f "$data/bevscope_infos_val.pkl" ]; then
    "$py" tools/create_data.py nuscenes --root-path "$data" \
        --out-dir "$data" --version v1.0-mini
fi
"$py" tools/train.py "$config" --work-dir "$work" \
    --cfg-options "train_dataloader.dataset.data_root=$data/" \
    "val_dataloader.dataset.data_root=$data/" \
    "test_dataloader.dataset.data_root=$data/"
"$py" tools/test.py "$config" "$(cat "$work/last_checkpoint")" \
    --work-dir "$work" \
    --cfg-options "test_dataloader.dataset.data_root=$data/"
