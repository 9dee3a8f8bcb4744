#!/usr/bin/env bash
# The one-hour CPU recipe of the bundled `tiny` normal estimator (stage 1, issue "Learned prior").
#
#   tools/train_normal_tiny.sh             # data, 55-min training, held-out evaluation, ship weights
#   RESUME=1 tools/train_normal_tiny.sh    # continue an interrupted run (existing data is kept)
#
# 1. data: `omnivo synth pairs` (mixed layouts, seed 1000) + `omnivo synth sequence` (seeds 2000+i)
#    for training; held-out pairs with seed 9000 (disjoint scenes) for validation and evaluation;
# 2. `omnivo train --stage normal` with tools/configs/normal_tiny.yaml (the schedule follows a
#    BUDGET_MIN wall-clock budget, so the run ends on time with a fully decayed learning rate);
# 3. `omnivo eval-normals` on the held-out pairs at 512x256: full images and centre 180°x180° crops
#    ($RESULTS/normal_tiny_eval*.json, with the CPU inference time per image);
# 4. ships the weights to SHIP_TO (default omnivo/nets/weights/normal_tiny.pt, the default of
#    `omnivo normals`) with its model card (same name, .md and .json).
#
# Environment (defaults): WORK=/tmp/omnivo_normal_tiny, TRAIN_PAIRS=2000, VAL_PAIRS=200,
# SEQUENCES=4, SEQ_FRAMES=60, SYNTH_WORKERS=2, BUDGET_MIN=55, PYTHON=.venv/bin/python, SHIP_TO,
# RESULTS=results.
# Data generation is not part of the budget (≈ 1–3 pairs/s with 2 workers at 512x256).
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-.venv/bin/python}
WORK=${WORK:-/tmp/omnivo_normal_tiny}
DATA=$WORK/data
RUN=$WORK/run
TRAIN_PAIRS=${TRAIN_PAIRS:-2000}
VAL_PAIRS=${VAL_PAIRS:-200}
SEQUENCES=${SEQUENCES:-4}
SEQ_FRAMES=${SEQ_FRAMES:-60}
SYNTH_WORKERS=${SYNTH_WORKERS:-2}
BUDGET_MIN=${BUDGET_MIN:-55}
SHIP_TO=${SHIP_TO:-omnivo/nets/weights/normal_tiny.pt}
RESULTS=${RESULTS:-results}
SIZE=512x256
export OMP_WAIT_POLICY=PASSIVE  # idle OpenMP threads sleep: much faster on a small shared CPU
omnivo() { "$PY" -m omnivo.cli.main "$@"; }
# shellcheck source=tools/training_data.sh
. tools/training_data.sh

# -- 1. data ------------------------------------------------------------------------------------
make_training_data

# -- 2. training --------------------------------------------------------------------------------
RESUME_FLAG=()
[ "${RESUME:-0}" = 1 ] && [ -f "$RUN/last.pt" ] && RESUME_FLAG=(--resume)
omnivo train --stage normal --config tools/configs/normal_tiny.yaml --out "$RUN" "${RESUME_FLAG[@]}" \
    --set "data.train=[$DATA/train_pairs, $DATA/train_sequences]" --set "data.val=[$DATA/val_pairs]" \
    --set "train.time_budget_min=$BUDGET_MIN" --set "notes='data: $COMMANDS'"

# -- 3. held-out evaluation at 512x256 ------------------------------------------------------------
mkdir -p "$RESULTS"
omnivo eval-normals "$DATA/val_pairs" --checkpoint "$RUN/final.pt" --size 512 256 \
    --out "$RESULTS/normal_tiny_eval.json" --quiet
omnivo eval-normals "$DATA/val_pairs" --checkpoint "$RUN/final.pt" --size 512 256 --crop-deg 180 180 \
    --out "$RESULTS/normal_tiny_eval_crop180.json" --quiet

# -- 4. ship the weights and the model card -------------------------------------------------------
"$PY" - "$RUN" "$SHIP_TO" "$RESULTS" <<'EOF'
import json, shutil, sys
from pathlib import Path
from omnivo.train.model_card import write_model_card

run, weights, results = (Path(a) for a in sys.argv[1:4])
card = json.loads((run / "model_card.json").read_text())
card["title"] = "omnivo normal estimator, tiny preset (bundled default)"
card["model"]["weights"] = weights.name
card["held-out evaluation at 512x256 (full images)"] = json.loads((results / "normal_tiny_eval.json").read_text())
card["held-out evaluation at 512x256 (centre 180°x180° crops)"] = json.loads(
    (results / "normal_tiny_eval_crop180.json").read_text())
card["recipe"] = "tools/train_normal_tiny.sh (config tools/configs/normal_tiny.yaml)"
weights.parent.mkdir(parents=True, exist_ok=True)
shutil.copyfile(run / "final.pt", weights)
print("shipped", weights, f"({weights.stat().st_size / 1e6:.1f} MB) and", write_model_card(weights.with_suffix(""), card))
EOF
