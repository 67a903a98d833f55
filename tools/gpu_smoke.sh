#!/usr/bin/env bash
# GPU smoke test of the full-size path (issue 12, part 3): a short training of the full-size config
# through tools/dist_train.sh on 1 GPU, a test pass of its checkpoint on a few samples through
# tools/dist_test.sh, then iterations/s, peak GPU memory and the loss at the first and last iteration
# (tools/gpu_smoke_report.py, from the training's mmengine scalars.json or text log).
#
# Without a CUDA GPU it says so, runs nothing and exits 0 (--require-gpu: exits 3 instead).
#
# Usage: bash tools/gpu_smoke.sh [options]
#   --config FILE        full-size config (default configs/shelfocc/lss-c2h_r50_fpn_8xb4-24e_shelfocc-nus_occ3d-nus.py)
#   --data-root DIR      data root of the config's datasets (default data/nuscenes/)
#   --ann-file FILE      training info file, relative to the data root (default shelfocc_nuscenes_infos_train.pkl)
#   --val-ann-file FILE  test info file, relative to the data root (default shelfocc_nuscenes_infos_val.pkl)
#   --iters N            training iterations (default 50): one epoch of N x batch-size training samples
#   --test-samples K     samples of the test pass (default 8)
#   --work-dir DIR       default work_dirs/gpu_smoke (removed first: the smoke starts from scratch)
#   --no-pretrained      random-initialised backbone (machines without the ImageNet weights)
#   --require-gpu        no CUDA GPU is an error (exit 3), not a skip
# Environment: PYTHON (default python) runs the probe and the report; dist_train.sh / dist_test.sh run
# `python` from PATH, as they always do. PORT as for those scripts.
set -euo pipefail

HERE=$(cd "$(dirname "$0")" && pwd)
PYTHON=${PYTHON:-python}
CONFIG=configs/shelfocc/lss-c2h_r50_fpn_8xb4-24e_shelfocc-nus_occ3d-nus.py
DATA_ROOT=data/nuscenes/
ANN_FILE=shelfocc_nuscenes_infos_train.pkl
VAL_ANN_FILE=shelfocc_nuscenes_infos_val.pkl
ITERS=50
TEST_SAMPLES=8
WORK_DIR=work_dirs/gpu_smoke
PRETRAINED=1
REQUIRE_GPU=0

usage() { sed -n '2,21p' "$0" | sed 's/^# \{0,1\}//'; }
die() { echo "gpu_smoke: $*" >&2; exit 2; }
need() { [ "$#" -ge 2 ] && [ -n "$2" ] || die "$1 needs a value"; }
positive() { [[ "$2" =~ ^[1-9][0-9]*$ ]] || die "$1 must be a positive integer, got '$2'"; }

while [ "$#" -gt 0 ]; do
    case "$1" in
        --config) need "$@"; CONFIG=$2; shift 2 ;;
        --data-root) need "$@"; DATA_ROOT=$2; shift 2 ;;
        --ann-file) need "$@"; ANN_FILE=$2; shift 2 ;;
        --val-ann-file) need "$@"; VAL_ANN_FILE=$2; shift 2 ;;
        --iters) need "$@"; positive "$1" "$2"; ITERS=$2; shift 2 ;;
        --test-samples) need "$@"; positive "$1" "$2"; TEST_SAMPLES=$2; shift 2 ;;
        --work-dir) need "$@"; WORK_DIR=$2; shift 2 ;;
        --no-pretrained) PRETRAINED=0; shift ;;
        --require-gpu) REQUIRE_GPU=1; shift ;;
        -h|--help) usage; exit 0 ;;
        *) die "unknown argument '$1' (see --help)" ;;
    esac
done

if ! GPU=$("$PYTHON" "$HERE/gpu_smoke_report.py" probe); then
    if [ "$REQUIRE_GPU" = 1 ]; then
        echo "gpu_smoke: $GPU; --require-gpu: failing" >&2
        exit 3
    fi
    echo "gpu_smoke: $GPU; nothing run (the full-size smoke needs a CUDA GPU; --require-gpu makes this an error)"
    exit 0
fi
echo "gpu_smoke: GPU $GPU"

[ -f "$CONFIG" ] || die "config $CONFIG not found"
DATA_ROOT="${DATA_ROOT%/}/"
for f in "$ANN_FILE" "$VAL_ANN_FILE"; do
    [ -f "$DATA_ROOT$f" ] || die "info file $DATA_ROOT$f not found (--data-root / --ann-file / --val-ann-file)"
done

BATCH=$("$PYTHON" -c "from mmengine.config import Config; import sys; \
print(Config.fromfile(sys.argv[1]).train_dataloader.batch_size)" "$CONFIG")
ROOTS=(train_dataloader.dataset.data_root="$DATA_ROOT" val_dataloader.dataset.data_root="$DATA_ROOT"
       test_dataloader.dataset.data_root="$DATA_ROOT")
# one epoch of ITERS x BATCH samples, the loss logged at every iteration (no smoothing window), no
# validation; the validation set cut to the test samples (ShelfOccLabelQualityHook scores the labels on it
# before training and testing)
TRAIN_OPTS=("${ROOTS[@]}" train_dataloader.dataset.ann_file="$ANN_FILE"
            train_dataloader.dataset.indices=$((ITERS * BATCH)) train_cfg.max_epochs=1 train_cfg.val_begin=2
            default_hooks.logger.interval=1 log_processor.window_size=1 default_hooks.checkpoint.interval=1
            val_dataloader.dataset.ann_file="$VAL_ANN_FILE" val_dataloader.dataset.indices="$TEST_SAMPLES")
[ "$PRETRAINED" = 1 ] || TRAIN_OPTS+=(model.img_backbone.init_cfg=None)
TEST_OPTS=("${ROOTS[@]}" val_dataloader.dataset.ann_file="$VAL_ANN_FILE" val_dataloader.dataset.indices="$TEST_SAMPLES"
           test_dataloader.dataset.ann_file="$VAL_ANN_FILE" test_dataloader.dataset.indices="$TEST_SAMPLES")

rm -rf "$WORK_DIR"
mkdir -p "$WORK_DIR"
echo "gpu_smoke: training $ITERS iterations of $CONFIG (batch $BATCH, 1 GPU) -> $WORK_DIR/train"
bash "$HERE/dist_train.sh" "$CONFIG" 1 --work-dir "$WORK_DIR/train" --cfg-options "${TRAIN_OPTS[@]}"
CKPT="$WORK_DIR/train/epoch_1.pth"
[ -f "$CKPT" ] || die "the training wrote no $CKPT"
echo "gpu_smoke: test pass on $TEST_SAMPLES samples of $DATA_ROOT$VAL_ANN_FILE"
START=$(date +%s.%N)
bash "$HERE/dist_test.sh" "$CONFIG" "$CKPT" 1 --work-dir "$WORK_DIR/test" --json "$WORK_DIR/test_metrics.json" \
    --cfg-options "${TEST_OPTS[@]}"
END=$(date +%s.%N)
"$PYTHON" "$HERE/gpu_smoke_report.py" report "$WORK_DIR/train" --expect-iters "$ITERS" \
    --test-json "$WORK_DIR/test_metrics.json" --test-seconds "$(awk "BEGIN {print $END - $START}")" \
    --json "$WORK_DIR/summary.json"
