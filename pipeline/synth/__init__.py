"""The synthetic gait generator with analytic ground truth (:mod:`~pipeline.synth.gait` over the closed-form
:mod:`~pipeline.synth.model`), its obstacle courses (:mod:`~pipeline.synth.courses`) and the committed samples
(:mod:`~pipeline.synth.samples`: ``python -m pipeline.synth.samples OUTDIR``)."""
