baseline: 0.2
fps: 10.0
name: omnivo-synth-indoor-seed1
notes: omnivo synth sequence sequences/sample --frames 40 --size 512x256 --layout
  indoor --seed 1 --speed 1.0 --jpeg-quality 95 --no-depth --no-extras --workers 2
  --overwrite
