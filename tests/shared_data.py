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
