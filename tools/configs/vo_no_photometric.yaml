# The photometric-refinement ablation: the 3D-3D alignment alone (omnivo run SEQ --config tools/configs/vo_no_photometric.yaml)
photometric:
  enabled: false
