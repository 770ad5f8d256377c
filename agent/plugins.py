"""A user's own augmentations, in a module of their own: found, hashed, imported, and checked again in the job.

Importing a plugin runs its code. Only a grid (or a command line's ``--plugin``) names one; a run's resolved
config records what it used, :func:`identity` (module, the sha256 of its code (:func:`code_hash`), its package's
version) and the
paper's vocabulary of each op it registered, so that what reads a run (reports, sync, exports) needs no import.
A job imports only the plugins its launcher read from the grid (:class:`Plugin`, with the file's location), and
only when the file still has the hash the run was registered with (:func:`load_checked`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from agent.errors import PluginError


@dataclasses.dataclass(frozen=True)
class Plugin:
    """A plugin module as found on disk: where, and the hash of the code it runs (:func:`code_hash`)."""

    module: str
    """The dotted module name the grid gives, e.g. ``my_lab.ops``."""
    root: str
    """The folder it is imported from (the grid's folder or a ``sys.path`` entry), absolute."""
    file: str
    """The module's file, absolute."""
    sha256: str
    """:func:`code_hash` of its code when it was found."""
    version: str | None = None
    """The version of the installed distribution that holds the file; None for a loose file."""
    ops: tuple[str, ...] = ()
    """The augmentations its import registered (filled by :func:`load`)."""

    def to_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "ops": list(self.ops)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Plugin:
        return cls(**{**data, "ops": tuple(data.get("ops", ()))})


def code_hash(module: str, root: str | Path) -> str:
    """The sha256 of the code ``module`` (found under ``root``) runs, read without running it.

    A module of a package (``my_lab.ops``, or a package ``my_lab`` itself): every ``.py`` file under the top
    package's folder (``root/my_lab``, at any depth), sorted by path, each as its path relative to ``root`` and
    its bytes, so a changed sibling module the op imports (``my_lab/util.py``) changes the hash as the op's own
    file does. A loose module (``ops.py`` directly in ``root``): its file alone, since its folder is the grid's
    folder or a ``sys.path`` entry whose other files are not its code (a loose module's own imports of other
    loose files are not covered: make them a package to cover them)."""
    base = Path(root)
    top = base / module.split(".")[0]
    packaged = "." in module or (top / "__init__.py").is_file()  # (a namespace package has no __init__.py)
    files = sorted(top.rglob("*.py")) if packaged else [base / f"{module}.py"]
    digest = hashlib.sha256()
    for file in files:
        digest.update(file.relative_to(base).as_posix().encode() + b"\0")
        data = file.read_bytes()
        digest.update(len(data).to_bytes(8, "big") + data)
    return digest.hexdigest()


def locate(module: str, roots: Sequence[str | Path]) -> Plugin:
    """Find ``module``'s file under the first of ``roots`` (then ``sys.path``) that holds it, without running it."""
    parts = module.split(".")
    for root in [*roots, *sys.path]:
        base = Path(root or ".").resolve()
        for candidate in (base.joinpath(*parts).with_suffix(".py"), base.joinpath(*parts, "__init__.py")):
            if candidate.is_file():
                return Plugin(module=module, root=str(base), file=str(candidate), sha256=code_hash(module, base),
                              version=_version_of(candidate, module, base))
    raise PluginError(f"plugin {module!r} not found: no {'/'.join(parts)}.py (or package) in "
                      f"{', '.join(str(Path(r).resolve()) for r in roots)}, nor on sys.path")


def _version_of(file: Path, module: str, root: Path) -> str | None:
    """The version of the installed distribution that holds ``file`` (among its files, or under the folder it is
    installed from in editable mode): the one named as ``module``'s top package, or for a file in site-packages
    the one that provides that package; None for a loose file."""
    import site
    from importlib import metadata

    top = module.split(".")[0]
    names = [top]
    if str(root) in {str(Path(p).resolve()) for p in [*site.getsitepackages(), site.getusersitepackages()]}:
        names += metadata.packages_distributions().get(top, [])  # (a scan of every distribution: seconds)
    for name in names:
        try:
            version = _holds(metadata.distribution(name), file)
        except metadata.PackageNotFoundError:
            continue
        if version:
            return version
    return None


def _holds(dist, file: Path) -> str | None:
    """``dist``'s version if ``file`` is one of its files or lies under the folder it is installed from in
    editable mode, else None."""
    import json
    from urllib.parse import unquote, urlparse

    if any(Path(dist.locate_file(f)).resolve() == file for f in dist.files or () if f.name == file.name):
        return dist.version
    try:
        origin = json.loads(dist.read_text("direct_url.json") or "{}")
    except ValueError:
        return None
    if origin.get("dir_info", {}).get("editable") and str(origin.get("url", "")).startswith("file:"):
        folder = Path(unquote(urlparse(origin["url"]).path)).resolve()
        return dist.version if file.is_relative_to(folder) else None
    return None


def load(plugin: Plugin) -> Plugin:
    """Import ``plugin`` (it runs its code) and return it with the ops it registered. A module of that name
    already imported from another file, or one whose import fails, is a :class:`PluginError`."""
    from agent.augment import AUGMENTATIONS

    existing = sys.modules.get(plugin.module)
    if existing is not None:
        if Path(getattr(existing, "__file__", "") or "").resolve() != Path(plugin.file):
            raise PluginError(f"plugin {plugin.module!r}: a module of that name is already imported from "
                              f"{getattr(existing, '__file__', None)}, not {plugin.file}; rename one of them")
        return dataclasses.replace(plugin, ops=tuple(getattr(existing, "_augstudy_ops", ())))
    before = set(AUGMENTATIONS.names())
    if plugin.root not in sys.path:
        sys.path.insert(0, plugin.root)
    try:
        loaded = importlib.import_module(plugin.module)
    except Exception as e:  # noqa: BLE001 - the user's code: any error is theirs, in one line
        sys.modules.pop(plugin.module, None)
        line = getattr(e, "lineno", None)
        raise PluginError(f"plugin {plugin.module!r} ({plugin.file}) failed to import: {type(e).__name__}: {e}"
                          + (f" (line {line})" if line else "")) from None
    if Path(loaded.__file__ or "").resolve() != Path(plugin.file):
        raise PluginError(f"plugin {plugin.module!r} imported from {loaded.__file__}, not {plugin.file}: another "
                          "module of that name comes first on sys.path; rename one of them")
    ops = tuple(sorted(set(AUGMENTATIONS.names()) - before))
    loaded._augstudy_ops = ops
    return dataclasses.replace(plugin, ops=ops)


def vocabulary(op: str) -> dict[str, Any]:
    """The paper's vocabulary that the op ``op`` declares (:data:`agent.augment.vocabulary.VOCABULARY`)."""
    from agent.augment import AUGMENTATIONS
    from agent.augment.vocabulary import VOCABULARY

    cls = AUGMENTATIONS[op]
    return {k: getattr(cls, k) for k in VOCABULARY}


def identity(plugin: Plugin, ops: Iterable[str]) -> dict[str, Any]:
    """What a run's config records of ``plugin``: module, hash, version and the vocabulary of the ``ops`` it uses
    (no location: moving a folder does not change a run's id; a changed file does)."""
    return {"module": plugin.module, "sha256": plugin.sha256, "version": plugin.version,
            "ops": {op: vocabulary(op) for op in sorted(ops)}}


def ops_of(spec: Any) -> set[str]:
    """Every op name in an augmentation spec (a fusion scheme's members, at any depth)."""
    if isinstance(spec, str):
        return {spec}
    if isinstance(spec, Mapping):
        names = {spec["name"]} if isinstance(spec.get("name"), str) else set()
        return names.union(*(ops_of(v) for k, v in spec.items() if k != "name"))
    if isinstance(spec, (list, tuple)):
        return set().union(*(ops_of(v) for v in spec))
    return set()


def load_checked(run_id: str, recorded: Sequence[Mapping[str, Any]], given: Sequence[Plugin],
                 grid_hint: str = "its grid") -> None:
    """Import, for the run ``run_id``, each plugin its config ``recorded``, from where its launcher found it
    (``given``, read from the grid): a plugin the grid did not give is refused without import, and so is a file
    whose hash is not the one the run was registered with."""
    by_module = {p.module: p for p in given}
    for entry in recorded:
        plugin = by_module.get(entry["module"])
        if plugin is None:
            raise PluginError(f"run {run_id} names plugin {entry['module']!r}, which its launcher did not read from "
                              f"a grid: only a grid names a plugin (importing one runs its code); launch the run from "
                              f"{grid_hint} (study launch GRID)")
        now = code_hash(plugin.module, plugin.root) if Path(plugin.file).is_file() else "missing"
        if now != entry["sha256"]:
            raise PluginError(f"run {run_id}: plugin {plugin.module} ({plugin.file}, or a file of its package) "
                              "changed since the run was "
                              f"registered (sha256 {entry['sha256'][:12]}, now {now[:12]}): restore the file, or "
                              "register the new version as a study of its own (a new study: name in the grid, "
                              "then study launch GRID)")
        load(plugin)
