"""Where the tests find their data: the committed samples, and the real clips in ``$ELASTIC_MOCAP_DATA/bvh/``.

``ELASTIC_MOCAP_DATA`` names the folder that holds the real clips' ``bvh/`` folder (default ``../shared/data``
beside the repository), so the real-clip tests run on any machine that has the clips somewhere (issue 26). Tests
that read them are marked ``needs_data`` / ``needs_bandai``: they skip, naming the folder and the variable, only
where it is absent.
"""

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO / "sample_bvh"
DATA_ENV = "ELASTIC_MOCAP_DATA"
DATA_ROOT = Path(os.environ.get(DATA_ENV) or REPO.parent / "shared" / "data").expanduser()
DATA = DATA_ROOT / "bvh"
BANDAI = DATA / "bandai-namco"
CMU = DATA / "cmu"


def missing(what: str, path: Path) -> str:
    """A skip reason for absent real clips: what was looked for, where, and the variable that moves it."""
    return f"{what} not found at {path} (set {DATA_ENV} to the folder holding bvh/)"


needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=missing("shared real clips", DATA))
needs_bandai = pytest.mark.skipif(not BANDAI.is_dir(), reason=missing("shared Bandai-Namco clips", BANDAI))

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
    from pipeline.io.bvh import format_bvh
    from pipeline.synth.gait import GaitParams, generate

    params = {"n_steps": 4, "fps": 30.0, "start_frames": 10, "stop_frames": 10, **kw}
    motion, _ = generate(GaitParams(**params))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(format_bvh(motion, 4))
    return path
