"""What a run's config records of a plugin it uses (:func:`agent.plugins.identity`), checked as data: nothing
is imported, so :class:`agent.config.RunConfig` checks its ``plugins`` without the plugin machinery."""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

from agent.errors import ConfigError, PluginError

_MODULE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")
_SHA256 = re.compile(r"[0-9a-f]{64}")


def check_module_name(module: Any, where: str) -> str:
    if not isinstance(module, str) or not _MODULE.fullmatch(module):
        raise PluginError(f"{where}: must be an importable module name such as my_lab.ops; got {module!r}")
    return module


def check_identity(entry: Any, where: str) -> dict[str, Any]:
    """A run config's ``plugins`` entry checked (as data: nothing imported)."""
    if not isinstance(entry, Mapping) or set(entry) != {"module", "sha256", "version", "ops"}:
        raise ConfigError(f"{where}: must be a mapping of module, sha256, version and ops; got {entry!r}")
    check_module_name(entry["module"], f"{where}.module")
    if not isinstance(entry["sha256"], str) or not _SHA256.fullmatch(entry["sha256"]):
        raise ConfigError(f"{where}.sha256: must be 64 lower-case hex digits; got {entry['sha256']!r}")
    if entry["version"] is not None and not isinstance(entry["version"], str):
        raise ConfigError(f"{where}.version: must be a string or null; got {entry['version']!r}")
    if not isinstance(entry["ops"], Mapping) or not all(isinstance(k, str) and isinstance(v, Mapping)
                                                          for k, v in entry["ops"].items()):
        raise ConfigError(f"{where}.ops: must map op names to their vocabulary; got {entry['ops']!r}")
    return dict(entry)
