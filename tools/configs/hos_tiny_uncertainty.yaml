# Stage 3 (uncertainty) of the `tiny` recipe: only the uncertainty ConvGRU trains, from the stage-2
# weights (tools/train_hos_tiny.sh sets the paths).  Alone:
#   omnivo train --stage uncertainty --config tools/configs/hos_tiny_uncertainty.yaml --out /tmp/omnivo_hos_tiny/uncertainty
stage: uncertainty
model:
  stage2_checkpoint: /tmp/omnivo_hos_tiny/disparity/final.pt
data:
  train: [/tmp/omnivo_normal_tiny/data/train_pairs, /tmp/omnivo_normal_tiny/data/train_sequences]
  val: [/tmp/omnivo_normal_tiny/data/val_pairs]
  max_val_pairs: 50
  augment:
    resize_height: [256, 512]
    crop: [256, 256]
optim:
  lr: 4.0e-4
  weight_decay: 1.0e-5
  schedule: cosine
  warmup_steps: 50
  grad_clip: 1.0
train:
  steps: 5000
  time_budget_min: 20
  batch_size: 2
  num_workers: 1
  seed: 1
  log_every: 25
  checkpoint_every: 250
  eval_every: 0
  eval_batch_size: 2
