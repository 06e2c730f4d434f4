# elastic-mocap run configs/loop.yaml: a seamless walk cycle of the 6-step sample walk (travelling, feet pinned).
# Every key not given here keeps its default (configs/default.yaml documents them all).
# Paths in `job` are relative to this file.

loop:
  cycles: 1                   # consecutive gait cycles in the loop
  root: travel                # travel (the same travel and turn every cycle) | in-place (a treadmill)
  margin_s: 0.2               # the cycle keeps this far (seconds) from starts, stops, turns and foot lifts
  contacts: preserve          # preserve (planted feet pinned through the seam by leg IK) | off

export:
  usd: true                   # also write ../out/loop/walk_cycle.usda

job:
  kind: loop
  clip: ../sample_bvh/walk_6steps.bvh
  output: ../out/loop/walk_cycle.bvh
