# Two stereo worker threads at every width (the default, 0 = automatic, uses two only from 1024 px wide):
# to compare with one at 512x256 (omnivo run SEQ --config tools/configs/vo_stereo_workers_2.yaml)
pipeline:
  stereo_workers: 2
