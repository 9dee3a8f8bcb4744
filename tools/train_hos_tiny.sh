#!/usr/bin/env bash
# The CPU recipe of the bundled `tiny` H-OmniStereo checkpoint (stages 2-3, issue "Learned stereo").
# Needs the trained normal prior (stage 1, tools/train_normal_tiny.sh) at PRIOR.
#
#   tools/train_hos_tiny.sh                # data (if missing), stage 2, stage 3, evaluation, ship weights
#   RESUME=1 tools/train_hos_tiny.sh       # continue interrupted runs (finished stages are kept)
#   ABLATION=1 tools/train_hos_tiny.sh     # also train the side-CNN-only variant and write the prior ablation
#
# 1. data: the stage-1 recipe's folders (same commands and seeds, made here if missing): `omnivo synth
#    pairs` (mixed layouts, seed 1000) + `omnivo synth sequence` (seeds 2000+i) for training, held-out
#    pairs with seed 9000 (disjoint scenes) for validation and evaluation, all 512x256;
# 2. stage 2, `omnivo train --stage disparity` with tools/configs/hos_tiny.yaml: prior frozen, the
#    paper's augmentation (resize to 512x256..1024x512, 256x256 crops, per-camera jitter), a
#    BUDGET2_MIN wall-clock budget (the schedule follows it, so the run ends on time fully decayed);
# 3. stage 3, `omnivo train --stage uncertainty` with tools/configs/hos_tiny_uncertainty.yaml (only the
#    uncertainty ConvGRU trains), BUDGET3_MIN;
# 4. `omnivo eval-stereo` on the held-out pairs at 512x256 for hos, sgbm (the classical default) and
#    cubemap: $RESULTS/hos_tiny_eval_<backend>/stereo_eval.{md,json} (MAE, RMSE, BP-1/2, D1, overall
#    and low-texture, AUSE, time);
# 5. ships the stage-3 weights to SHIP_TO (default omnivo/nets/weights/hos_tiny.pt, the default of
#    `--stereo hos`) with its model card (same name, .md and .json), then times the shipped backend on
#    512x256 and 1024x512 pairs (tools/bench_stereo.py -> $RESULTS/hos_bench.json);
# 6. with ABLATION=1: tools/hos_prior_ablation.py (same network, side CNN alone, same budget)
#    -> $RESULTS/hos_prior_ablation.{md,json}.
#
# Environment (defaults): WORK=/tmp/omnivo_hos_tiny, DATA=/tmp/omnivo_normal_tiny/data (shared with
# stage 1), PRIOR=omnivo/nets/weights/normal_tiny.pt, TRAIN_PAIRS=2000, VAL_PAIRS=200, SEQUENCES=4,
# SEQ_FRAMES=60, BENCH_PAIRS=20, SYNTH_WORKERS=2, BUDGET2_MIN=80, BUDGET3_MIN=20, PYTHON=.venv/bin/python,
# SHIP_TO, RESULTS=results.  Data generation is not part of the budgets.
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-.venv/bin/python}
WORK=${WORK:-/tmp/omnivo_hos_tiny}
DATA=${DATA:-/tmp/omnivo_normal_tiny/data}
PRIOR=${PRIOR:-omnivo/nets/weights/normal_tiny.pt}
TRAIN_PAIRS=${TRAIN_PAIRS:-2000}
VAL_PAIRS=${VAL_PAIRS:-200}
SEQUENCES=${SEQUENCES:-4}
SEQ_FRAMES=${SEQ_FRAMES:-60}
BENCH_PAIRS=${BENCH_PAIRS:-20}
SYNTH_WORKERS=${SYNTH_WORKERS:-2}
BUDGET2_MIN=${BUDGET2_MIN:-80}
BUDGET3_MIN=${BUDGET3_MIN:-20}
SHIP_TO=${SHIP_TO:-omnivo/nets/weights/hos_tiny.pt}
RESULTS=${RESULTS:-results}
SIZE=512x256
export OMP_WAIT_POLICY=PASSIVE  # idle OpenMP threads sleep: much faster on a small shared CPU
omnivo() { "$PY" -m omnivo.cli.main "$@"; }
# shellcheck source=tools/training_data.sh
. tools/training_data.sh

if [ ! -f "$PRIOR" ]; then
    echo "train_hos_tiny: the normal prior $PRIOR is missing; train it first (tools/train_normal_tiny.sh)" >&2
    exit 1
fi

# -- 1. data (the stage-1 recipe's commands and seeds) ------------------------------------------------
make_training_data
[ -f "$DATA/bench_1024/pairs.json" ] || omnivo synth pairs "$DATA/bench_1024" --count "$BENCH_PAIRS" \
    --size 1024x512 --layout mixed --seed 9100 --workers "$SYNTH_WORKERS" --overwrite
TRAIN_SET=(--set "data.train=[$DATA/train_pairs, $DATA/train_sequences]" --set "data.val=[$DATA/val_pairs]")

# -- 2-3. training: stage 2 (disparity), stage 3 (uncertainty) -----------------------------------------
run_stage() {  # stage config out budget [--set ...]
    local stage=$1 config=$2 out=$3 budget=$4
    shift 4
    if [ -f "$out/final.pt" ]; then
        echo "train_hos_tiny: $out/final.pt exists, stage $stage kept"
        return
    fi
    local resume=()
    [ "${RESUME:-0}" = 1 ] && [ -f "$out/last.pt" ] && resume=(--resume)
    omnivo train --stage "$stage" --config "$config" --out "$out" "${resume[@]}" "${TRAIN_SET[@]}" \
        --set "train.time_budget_min=$budget" --set "notes='data: $COMMANDS'" "$@"
}
run_stage disparity tools/configs/hos_tiny.yaml "$WORK/disparity" "$BUDGET2_MIN" \
    --set "model.prior_checkpoint=$PRIOR"
run_stage uncertainty tools/configs/hos_tiny_uncertainty.yaml "$WORK/uncertainty" "$BUDGET3_MIN" \
    --set "model.stage2_checkpoint=$WORK/disparity/final.pt"

# -- 4. held-out evaluation at 512x256 -------------------------------------------------------------------
mkdir -p "$RESULTS"
omnivo eval-stereo "$DATA/val_pairs" --stereo hos --set "checkpoint=$WORK/uncertainty/final.pt" \
    --out "$RESULTS/hos_tiny_eval_hos" --quiet
for backend in sgbm cubemap; do
    omnivo eval-stereo "$DATA/val_pairs" --stereo "$backend" --out "$RESULTS/hos_tiny_eval_$backend" --quiet
done

# -- 5. ship the weights and the model card, time the shipped backend ------------------------------------
"$PY" - "$WORK/uncertainty" "$SHIP_TO" "$RESULTS" <<'EOF'
import json, shutil, sys
from pathlib import Path
from omnivo.train.model_card import write_model_card

run, weights, results = (Path(a) for a in sys.argv[1:4])
card = json.loads((run / "model_card.json").read_text())
stage2 = json.loads((run.parent / "disparity" / "model_card.json").read_text())
card["title"] = "omnivo H-OmniStereo matching network, tiny preset (bundled default of --stereo hos)"
card["model"]["weights"] = weights.name
card["stage 2 (disparity) training"] = stage2["training"]
for backend in ("hos", "sgbm", "cubemap"):
    summary = json.loads((results / f"hos_tiny_eval_{backend}" / "stereo_eval.json").read_text())["summary"]
    card[f"held-out evaluation at 512x256: {backend}"] = summary
card["recipe"] = "tools/train_hos_tiny.sh (configs tools/configs/hos_tiny.yaml, hos_tiny_uncertainty.yaml)"
weights.parent.mkdir(parents=True, exist_ok=True)
shutil.copyfile(run / "final.pt", weights)
print("shipped", weights, f"({weights.stat().st_size / 1e6:.1f} MB) and", write_model_card(weights.with_suffix(""), card))
EOF
"$PY" tools/bench_stereo.py "$DATA/val_pairs" "$DATA/bench_1024" --backends hos sgbm --max-pairs "$BENCH_PAIRS" \
    --out "$RESULTS/hos_bench.json"

# -- 6. optional prior ablation ---------------------------------------------------------------------------
if [ "${ABLATION:-0}" = 1 ]; then
    "$PY" tools/hos_prior_ablation.py --config tools/configs/hos_tiny.yaml --val "$DATA/val_pairs" \
        --with-prior "$WORK/disparity/final.pt" --runs "$WORK/ablation" --out "$RESULTS/hos_prior_ablation" \
        "${TRAIN_SET[@]}" --set "train.time_budget_min=$BUDGET2_MIN" --set "model.prior_checkpoint=$PRIOR"
fi
