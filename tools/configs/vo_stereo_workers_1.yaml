# One stereo worker thread at every width (the default, 0 = automatic, uses two from 1024 px wide):
# to compare with two at 1024x512 (omnivo run SEQ --config tools/configs/vo_stereo_workers_1.yaml)
pipeline:
  stereo_workers: 1
