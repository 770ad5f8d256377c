"""The report's artifact modules: each draws figures and tables of the paper and registers them with
:func:`study.reports.artifact.artifact` (the per-study ones with ``study_artifact``); the catalogue
(:mod:`study.reports.catalogue`) imports them all."""
