# Stage 1, `tiny` preset: the one-hour CPU recipe (tools/train_normal_tiny.sh makes the data, sets
# data paths, budget and notes, evaluates and ships).  Alone:
#   omnivo train --stage normal --config tools/configs/normal_tiny.yaml --out /tmp/omnivo_normal_tiny/run
stage: normal
model:
  preset: tiny
data:
  train: [/tmp/omnivo_normal_tiny/data/train_pairs, /tmp/omnivo_normal_tiny/data/train_sequences]
  val: [/tmp/omnivo_normal_tiny/data/val_pairs]
  eval_size: [512, 256]
  augment:                 # the paper's resize 512x256..1024x512 + crop 512x256, at half size
    resize_height: [128, 256]
    crop: [128, 256]
optim:
  lr: 6.0e-4
  weight_decay: 0.05
  schedule: cosine
  warmup_steps: 300
  grad_clip: 1.0
train:
  steps: 8000              # an upper bound: the time budget ends the run (schedule follows it)
  time_budget_min: 55
  batch_size: 8
  num_workers: 1
  seed: 0
  log_every: 25
  checkpoint_every: 250
  eval_every: 0
  eval_batch_size: 2
