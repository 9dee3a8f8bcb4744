#!/usr/bin/env bash
# Issue 19's ablation of the normal prior in the `refine` network: the same recipe trained twice, side
# by side on the same rolling pool, once without and once with the heading-aligned normal prior of the
# bottom image among the inputs (model.normal_prior), then both benchmarked against sgbm.
#
#   tools/refine_normal_ablation.sh              # data, both trainings (STEPS each, concurrently), figures
#   SHIP_ONLY=1 tools/refine_normal_ablation.sh  # only the figures of finished runs
#
# 1. held-out pairs: `omnivo synth pairs` seed 9190 (32 pairs, 512x256: the recipe's), as a pool with
#    normals (tools/refine_pool.py --from-pairs --normals; the runs' monitoring only);
# 2. the training pool: tools/refine_pool.py --normals (the recipe's seed 1000, mixed layouts, 30 % strong
#    exposure mismatch; every pair also with the bundled normal network's normals): PREFILL_SCENES scenes
#    (4 pairs each) before the trainings start (two trainings leave the producer less time than the
#    recipe's one), then niced, beside both;
# 3. `omnivo train --stage refine --config tools/configs/refine.yaml` twice at once, STEPS steps each
#    (a step count, not the recipe's time budget: two runs sharing two cores get the same steps),
#    model.normal_prior false / true, everything else equal;
# 4. tools/bench_refine.py on the held-out pairs for each run's final.pt ->
#    $RESULTS/refine_ablation_{no_prior,prior}.json (each against sgbm, on the same pairs).
#
# Environment (defaults): WORK=/tmp/omnivo_refine_ablation, STEPS=1200, PREFILL_SCENES=40, KEEP=800, DEVICE=auto,
# SEED=0 (train.seed: the crops drawn and the initial weights; another seed writes run_VARIANT_seedN and
# refine_ablation_VARIANT_seedN.json), PYTHON=.venv/bin/python, RESULTS=results.
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-.venv/bin/python}
WORK=${WORK:-/tmp/omnivo_refine_ablation}
STEPS=${STEPS:-1200}
PREFILL_SCENES=${PREFILL_SCENES:-40}
KEEP=${KEEP:-800}
DEVICE=${DEVICE:-auto}
RESULTS=${RESULTS:-results}
SEED=${SEED:-0}
SUFFIX=$([ "$SEED" = 0 ] || echo "_seed$SEED")
export OMP_WAIT_POLICY=PASSIVE
omnivo() { "$PY" -m omnivo.cli.main "$@"; }
VARIANTS=(no_prior prior)
declare -A PRIOR=([no_prior]=false [prior]=true)

[ -f "$WORK/heldout/pairs.json" ] || omnivo synth pairs "$WORK/heldout" --count 32 --seed 9190 --size 512x256
[ -d "$WORK/heldout_pool" ] || "$PY" tools/refine_pool.py "$WORK/heldout_pool" --from-pairs "$WORK/heldout" --normals

if [ -z "${SHIP_ONLY:-}" ]; then
    have=$(ls "$WORK/pool" 2>/dev/null | wc -l)
    [ "$have" -ge $((4 * PREFILL_SCENES)) ] || "$PY" tools/refine_pool.py "$WORK/pool" --keep "$KEEP" --normals \
        --scenes $((PREFILL_SCENES - have / 4))
    nice -n 5 "$PY" tools/refine_pool.py "$WORK/pool" --keep "$KEEP" --normals > "$WORK/pool.log" 2>&1 &
    POOL_PID=$!
    trap 'kill $POOL_PID' EXIT
    pids=()
    for v in "${VARIANTS[@]}"; do
        omnivo train --stage refine --config tools/configs/refine.yaml --out "$WORK/run_$v$SUFFIX" \
            --set data.pool="$WORK/pool" --set "data.val=[$WORK/heldout_pool]" --set train.device="$DEVICE" \
            --set train.time_budget_min=null --set train.steps="$STEPS" --set model.normal_prior="${PRIOR[$v]}" \
            --set train.seed="$SEED" \
            --set 'notes="normal-prior ablation (tools/refine_normal_ablation.sh): model.normal_prior='"${PRIOR[$v]}"', '"$STEPS"' steps, seed '"$SEED"', both variants trained at once on one pool (tools/refine_pool.py --normals, seed 1000)"' \
            > "$WORK/train_$v$SUFFIX.log" 2>&1 &
        pids+=($!)
    done
    for p in "${pids[@]}"; do wait "$p"; done
fi

for v in "${VARIANTS[@]}"; do
    "$PY" tools/bench_refine.py "$WORK/heldout" --run "$WORK/run_$v$SUFFIX" --checkpoint "$WORK/run_$v$SUFFIX/final.pt" \
        --threads 2 --out "$RESULTS/refine_ablation_$v$SUFFIX.json"
done
