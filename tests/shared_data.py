"""Where the tests find their data: the committed samples, and the real clips in ../shared/data/bvh/.

Tests that read the real clips are marked ``needs_data`` / ``needs_bandai``: they skip, naming the folder, only
where it is absent (a clone without the shared folder beside it).
"""

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO / "sample_bvh"
DATA = REPO.parent / "shared" / "data" / "bvh"
BANDAI = DATA / "bandai-namco"

needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"shared real clips not found at {DATA}")
needs_bandai = pytest.mark.skipif(not BANDAI.is_dir(), reason=f"shared Bandai-Namco clips not found at {BANDAI}")

#: A two-joint clip (6-channel root, 3-channel child with an End Site, two frames): the BVH tests' base text.
SMALL_BVH = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT LeftUpLeg
\t{
\t\tOFFSET 1 -2 0.5
\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -3 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.0333333
1 2 3 10 20 30 -1 -2 -3
4 5 6 40 50 60 -4 -5 -6
"""


def synth_clip(path: Path, **kw) -> Path:
    """A small synthetic walk (4 steps at 30 fps unless ``kw`` says otherwise) written as BVH to ``path``."""
    from pipeline.bvh import format_bvh
    from pipeline.synth import GaitParams, generate

    params = {"n_steps": 4, "fps": 30.0, "start_frames": 10, "stop_frames": 10, **kw}
    motion, _ = generate(GaitParams(**params))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(format_bvh(motion, 4))
    return path
