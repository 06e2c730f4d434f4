"""Stage 5: turn a match into motion. A retime of B onto A (:mod:`~pipeline.blend.retime`, with the warp
tables), a blend at weight tau with the paper's four methods (:mod:`~pipeline.blend.pair` over the curve-level
:mod:`~pipeline.blend.curves`), and the matched span of clips of unequal length (:mod:`~pipeline.blend.span`)."""
