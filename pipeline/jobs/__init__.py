"""One job each, the stages run in order: a retime or blend of a pair (:mod:`~pipeline.jobs.retime_blend`), the
paper's comparison (:mod:`~pipeline.jobs.compare`), a retime onto beats (:mod:`~pipeline.jobs.beats`) and what
``inspect`` reports (:mod:`~pipeline.jobs.clip_info`); the input checks and the stages' options at their edge.

Kept empty on purpose: ``loop`` and ``view`` import :mod:`~pipeline.jobs.options` and
:mod:`~pipeline.jobs.validate` without paying for the matcher.
"""
