"""Files in and out: BVH (stage 1, read and write), USD export, atomic writes, the output-path checks, and the
edge of every job (a clip loaded with the ``parse`` options; the sidecar, output list and USD entry).

It knows nothing of the maths (:mod:`pipeline.elastic`) nor of the stages.
"""
