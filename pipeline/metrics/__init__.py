"""Measures of written motion that share no code with what they judge: a clip's and a comparison's metrics
(:mod:`~pipeline.metrics.clip`), smoothness from joint positions (:mod:`~pipeline.metrics.smoothness`) and foot
sliding as a viewer sees it (:mod:`~pipeline.metrics.sliding`)."""
