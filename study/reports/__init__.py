"""The paper's figures and tables, regenerated from the results database (see docs/reports.md).

:mod:`artifact` is the artifact type and its decorator; the artifact modules (:mod:`artifacts`: ``findings``,
``type_diversity``, ``hardness_probes``, ``evaluation``, ``setup``, ``illustrations``, ``fidelity``) register
their artifacts with it, and :mod:`catalogue` imports them all and looks them up. :mod:`render` draws an
artifact into files (:mod:`formats` for tables, :mod:`style` for the look), :mod:`index` and :mod:`site` write
the index and the report site, :mod:`verdicts` the claims' verdict tables, :mod:`studies` the per-study report.
What the artifacts share: :mod:`selection` (the runs an artifact draws), :mod:`iqm`, :mod:`curves`,
:mod:`diversity_axis`, :mod:`labels`, :mod:`paper` (the paper's numbers) and :mod:`progress`. The data are
read by :mod:`study.read` (one reader, one rule of what counts).
"""
