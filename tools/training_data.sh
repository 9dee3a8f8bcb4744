# Sourced by tools/train_normal_tiny.sh and tools/train_hos_tiny.sh: the training data both recipes
# share (same commands and seeds, so stage 2-3 reuse the stage-1 folders).
#
# make_training_data: makes what is missing under $DATA, with `omnivo synth` (the caller's `omnivo`
# function) at $SIZE with $SYNTH_WORKERS workers:
#   train_pairs/           $TRAIN_PAIRS pairs, mixed layouts, seed 1000
#   train_sequences/seq$i  $SEQUENCES sequences of $SEQ_FRAMES frames, indoor/outdoor, seeds 2000+i
#   val_pairs/             $VAL_PAIRS held-out pairs, mixed layouts, seed 9000 (disjoint scenes)
# and sets COMMANDS to a one-line record of those commands (for the model card).
make_training_data() {
    COMMANDS="omnivo synth pairs train_pairs --count $TRAIN_PAIRS --size $SIZE --layout mixed --seed 1000"
    [ -f "$DATA/train_pairs/pairs.json" ] || omnivo synth pairs "$DATA/train_pairs" --count "$TRAIN_PAIRS" \
        --size $SIZE --layout mixed --seed 1000 --workers "$SYNTH_WORKERS" --overwrite
    local layouts=(indoor outdoor) layout seed i
    for ((i = 0; i < SEQUENCES; i++)); do
        layout=${layouts[$((i % 2))]}
        seed=$((2000 + i))
        COMMANDS="$COMMANDS; omnivo synth sequence train_sequences/seq$i --frames $SEQ_FRAMES --size $SIZE --layout $layout --seed $seed"
        [ -f "$DATA/train_sequences/seq$i/calib.yaml" ] || omnivo synth sequence "$DATA/train_sequences/seq$i" \
            --frames "$SEQ_FRAMES" --size $SIZE --layout "$layout" --seed "$seed" --workers "$SYNTH_WORKERS" --overwrite
    done
    COMMANDS="$COMMANDS; held out: omnivo synth pairs val_pairs --count $VAL_PAIRS --size $SIZE --layout mixed --seed 9000"
    [ -f "$DATA/val_pairs/pairs.json" ] || omnivo synth pairs "$DATA/val_pairs" --count "$VAL_PAIRS" \
        --size $SIZE --layout mixed --seed 9000 --workers "$SYNTH_WORKERS" --overwrite
}
