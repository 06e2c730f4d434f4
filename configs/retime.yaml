# elastic-mocap run configs/retime.yaml: retime the late-starting, limping walk onto the 6-step walk (samples).
# Every key not given here keeps its default (configs/default.yaml documents them all).
# Paths in `job` are relative to this file.

landmarks:
  select: first:3             # the paper's K = 3 landmarks (knee crossings)

match:
  knee_signal_weight: 30.0    # also match the knee signal itself, so that held-out steps land where A's do
                              # (bench/quality.py, Bandai pairs, partial spans: 7-15 ms off; 0, the default, is the
                              # paper's curve)
  refine:
    enabled: true             # DP, then gradient refinement; the lower energy wins

export:
  usd: true                   # also write ../out/retime/limp_on_6steps.usda

job:
  kind: retime
  reference: ../sample_bvh/walk_6steps.bvh      # A: the timing to follow
  clip: ../sample_bvh/walk_limp_late.bvh        # B: the clip to retime
  output: ../out/retime/limp_on_6steps.bvh      # plus .bvh.json sidecar, .usda, .warp.json
