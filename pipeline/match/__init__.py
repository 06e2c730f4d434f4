"""Stage 4: match two curves with their landmarks through the elastic core (:mod:`~pipeline.match.pair`), choose
the matched spans of clips of unequal length (:mod:`~pipeline.match.free_ends`), and the DTW baseline it is
judged against (:mod:`~pipeline.match.dtw`)."""
