"""The seed waves of an adaptive study, as its grid was registered (docs/reports.md, "Adaptive studies")."""

from __future__ import annotations


def registered_waves(store, study: str) -> tuple[int, ...] | None:
    """The waves of ``study``'s grid as registered (None: not adaptive, or a grid that no longer reads)."""
    from study.errors import ConfigError
    from study.grid import settings
    from study.grid.profiles import top_keys
    from study.grid.syntax import Source, parse_yaml

    if study not in store.studies():
        return None
    path, text = store.study_grid(study)
    try:  # its top-level keys and profiles only: building every run of a paper grid takes a second
        src = Source(parse_yaml(text, path or study), path or study)
        top = top_keys(src, None)
        return settings.adaptive(src, top.get("adaptive"), settings.seeds(src, top.get("seeds", 1)))
    except (ConfigError, OSError):
        return None
