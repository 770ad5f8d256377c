"""The paper's figures and tables, regenerated from the results database (see docs/reports.md).

:mod:`registry` holds every artifact by its LaTeX label, with the cells it draws; :mod:`data` reads a
study and applies the one rule of what counts (also for the notebook API); :mod:`render` writes figures,
tables and the index; :mod:`studies` is the per-study report; the artifact modules are :mod:`findings`
(the rethinking part), :mod:`evaluation`, :mod:`setup` and :mod:`illustrations`.
"""
