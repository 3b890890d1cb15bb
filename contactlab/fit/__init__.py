"""The optimizer that fits two bodies to 2D keypoints and a contact signature.

Modules: ``terms`` (loss terms as tensor functions), ``camera`` (pinhole
camera), ``priors`` (pose limits and shape prior), ``init`` (start from
keypoints), ``fitter`` (the step-by-step, streaming two-stage fitter) and
``metrics`` (PCC, contact F1, interpenetration, MPJPE). Nothing here knows
widgets, threads or the store.
"""
