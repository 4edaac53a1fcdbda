"""Depth evaluation (paper Tables 1-2): metrics, the published protocols, inference, reports.

Modules: ``metrics`` (pure per-image metrics), ``protocols`` (ADDS / RNW-STEPS / md4all presets),
``testset`` (test frames and GT at evaluation resolution), ``inference`` (model loading, prediction,
resizing), ``evaluate`` (scoring and baselines), ``clusters`` (the test set's groups of correlated images:
scenes, stretches of a run), ``paper`` (the published numbers), ``report`` (markdown, figure, CSVs).
"""
