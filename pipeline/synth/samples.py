"""Regenerate the committed synthetic sample clips: ``python -m pipeline.synth.samples OUTDIR``.

Each clip is written as ``NAME.bvh`` (precision 4) with its ground truth ``NAME.bvh.json`` (see
:mod:`pipeline.synth.gait`). The output is byte-for-byte deterministic, so ``make samples`` followed by ``git diff``
shows nothing unless the generator changed.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pipeline.synth.gait import GaitParams, generate, write_clip

#: name -> parameters of the committed samples (small: each BVH under about 150 KB).
SAMPLES: dict[str, GaitParams] = {
    "walk_4steps": GaitParams(n_steps=4, cadence=120.0, fps=120.0, start_frames=12, stop_frames=12,
                              jitter_deg=0.2, seed=1),
    "walk_6steps": GaitParams(n_steps=6, fps=60.0, start_frames=15, stop_frames=15, jitter_deg=0.2, seed=2),
    "walk_fast": GaitParams(n_steps=6, cadence=135.0, stride_length=150.0, arm_swing=28.0, fps=60.0,
                            start_frames=15, stop_frames=15, jitter_deg=0.2, seed=3),
    "walk_limp_left": GaitParams(n_steps=6, limp=0.7, limp_side="left", fps=60.0, start_frames=15,
                                 stop_frames=15, jitter_deg=0.2, seed=4),
    # Starts later, walks faster and limps: its steps are out of phase with walk_6steps under a uniform stretch,
    # the case the landmark-guided warp is for (the pair `make demo` retimes and compares).
    "walk_limp_late": GaitParams(n_steps=6, cadence=125.0, stride_length=145.0, limp=0.5, limp_side="right",
                                 fps=60.0, start_frames=60, stop_frames=10, jitter_deg=0.2, seed=8),
    "walk_obstacle": GaitParams(n_steps=6, obstacle_step=2, fps=60.0, start_frames=15, stop_frames=15,
                                jitter_deg=0.2, seed=5),
    "walk_turning": GaitParams(n_steps=6, turn_rate_deg_per_step=15.0, heading_deg=30.0, fps=60.0,
                               start_frames=15, stop_frames=15, jitter_deg=0.2, seed=6),
    "walk_30fps": GaitParams(n_steps=6, fps=30.0, start_frames=8, stop_frames=8, tpose_frame=True,
                             scale=1.1, jitter_deg=0.2, gimbal_joint="LeftHand", seed=7),
}

#: Decimal places of the BVH numbers.
PRECISION = 4


def write_samples(outdir: str | Path) -> list[Path]:
    """Write every sample of :data:`SAMPLES` into ``outdir``; returns the written paths (BVH and JSON)."""
    out: list[Path] = []
    for name, params in SAMPLES.items():
        motion, truth = generate(params)
        out.extend(write_clip(Path(outdir) / f"{name}.bvh", motion, truth, precision=PRECISION))
    return out


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m pipeline.synth.samples OUTDIR", file=sys.stderr)
        return 2
    for p in write_samples(args[0]):
        print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
