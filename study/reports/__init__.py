"""The paper's figures and tables, regenerated from the results database (see docs/reports.md).

:mod:`registry` holds every artifact by its LaTeX label; :mod:`data` reads a study and applies the
missing-data policy; :mod:`render` writes figures, tables and the index; the artifact modules are
:mod:`findings` (the rethinking part), :mod:`evaluation`, :mod:`setup` and :mod:`illustrations`.
"""
