# The elastic Karcher mean of a folder of walks: `elastic-mocap run configs/mean.yaml`
# (or `elastic-mocap mean FOLDER -o OUT.bvh --config configs/mean.yaml`). Paths are relative to this file.
landmarks:
  select: matched             # the events of the mean and of each clip paired (the default)
mean:
  max_iter: 10
  tol: 5.0e-3
  reference: null             # null: the clip of median duration starts the iteration
  workers: 2
  common_steps: true          # the samples have 4 to 6 steps: average their common gait cycles
job:
  kind: mean
  clip: ../sample_bvh         # the folder of clips
  output: ../out/mean/mean.bvh
