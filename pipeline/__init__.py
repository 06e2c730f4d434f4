"""elastic-mocap: landmark-guided elastic shape analysis of motion capture.

Stages: parse (BVH) -> unroll -> landmarks -> match -> blend -> export (BVH, USD).
"""

__version__ = "0.1.0"
