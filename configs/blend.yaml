# elastic-mocap run configs/blend.yaml: half way between the 6-step walk and the obstacle walk (sample clips).
# Every key not given here keeps its default (configs/default.yaml documents them all).
# Paths in `job` are relative to this file.

landmarks:
  select: all                 # both clips have the same knee crossings: use every one of them

blend:
  method: elastic-landmarks   # linear | elastic | elastic-reparam | elastic-landmarks
  tau: 0.5                    # 0 = reference (A), 1 = clip (B)
  timing: interpolated
  anchoring: true

export:
  usd: true                   # also write ../out/blend/obstacle_half.usda

job:
  kind: blend
  reference: ../sample_bvh/walk_6steps.bvh      # A
  clip: ../sample_bvh/walk_obstacle.bvh         # B
  output: ../out/blend/obstacle_half.bvh        # plus .bvh.json sidecar and .usda
