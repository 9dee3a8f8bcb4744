# Stage 2 (disparity), `tiny` preset: the CPU recipe's first part (tools/train_hos_tiny.sh makes the
# data, sets the data paths, prior checkpoint, budget and notes, then runs stage 3 and evaluates).  Alone:
#   omnivo train --stage disparity --config tools/configs/hos_tiny.yaml --out /tmp/omnivo_hos_tiny/disparity
stage: disparity
model:
  preset: tiny
  prior_checkpoint: omnivo/nets/weights/normal_tiny.pt   # the frozen normal prior (stage 1)
data:
  train: [/tmp/omnivo_normal_tiny/data/train_pairs, /tmp/omnivo_normal_tiny/data/train_sequences]
  val: [/tmp/omnivo_normal_tiny/data/val_pairs]
  max_val_pairs: 50        # validation during/after training; the full 200 pairs: omnivo eval-stereo
  augment:                 # the paper's: resize to 512x256 .. 1024x512, crop 256x256, per-camera jitter
    resize_height: [256, 512]
    crop: [256, 256]
optim:
  lr: 4.0e-4
  weight_decay: 1.0e-5
  schedule: onecycle
  warmup_steps: 100
  grad_clip: 1.0
train:
  steps: 20000             # an upper bound: the time budget ends the run (the schedule follows it)
  time_budget_min: 80
  batch_size: 2
  num_workers: 1
  seed: 0
  log_every: 25
  checkpoint_every: 250
  eval_every: 0
  eval_batch_size: 2
