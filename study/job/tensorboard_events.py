"""TensorBoard event files of runs, with one set of tags (:func:`eval_scalars`, :func:`metric_tag`):

- live, as a run trains (the grid's ``launcher: {tensorboard: true}``, off by default): :func:`live` wraps the
  run's recorder in a :class:`TensorBoardRecorder`, which forwards every record and also writes it to
  ``<run dir>/tensorboard/``;
- from the database, for any study (``study export tensorboard``): :func:`export` writes one TensorBoard
  run per training run, ``OUT/<study>/<cell>/<task>/seed<k>/``, so ``tensorboard --logdir OUT`` compares
  cells (the run selector filters by any part of that path; the HParams tab has study, cell, task and
  seed as columns).

The tags: ``eval/return_mean``, ``eval/return_std`` and ``eval/length_mean`` (agent steps) over each
evaluation's episodes, and ``train/<metric>`` for every training metric, each at ``step`` = the
environment frame; the text ``run/config`` holds the run's resolved configuration. Only the
``tensorboard`` package is needed (through ``torch.utils.tensorboard``), and only when events are written:
importing ``study`` or ``agent`` never needs it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import sys
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from agent.errors import EnvironmentSetupError

INSTALL = 'pip install "augstudy[tensorboard]"'
FOLDER = "tensorboard"
"""The folder of a run's live events, in its run directory."""
CONFIG_TAG = "run/config"
EVENT_FILES = "events.out.tfevents.*"


def summary_writer() -> type:
    """``torch.utils.tensorboard.SummaryWriter``; a one-line error saying what to install without tensorboard."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        raise EnvironmentSetupError(f"TensorBoard event files need the tensorboard package: {INSTALL}") from None
    return SummaryWriter


def require() -> None:
    """Raise the one-line error of :func:`summary_writer` now (before runs start) when tensorboard is missing."""
    summary_writer()


# -- the tags (the live writer's and the export's) -------------------------------------------------------
def eval_scalars(returns: Sequence[float], lengths: Sequence[int]) -> dict[str, float]:
    """The scalars of one evaluation: its episodes' mean and std return and mean length (NaN if any return is)."""
    import numpy as np

    r, n = np.asarray(returns, dtype=float), np.asarray(lengths, dtype=float)
    return {"eval/return_mean": float(r.mean()), "eval/return_std": float(r.std()),
            "eval/length_mean": float(n.mean())}


def metric_tag(name: str) -> str:
    """The tag of training metric ``name`` (``episode_return``, ``critic_loss``, ``q_variance``, ...)."""
    return f"train/{name}"


def config_text(config: Mapping[str, Any], about: Mapping[str, Any]) -> str:
    """The ``run/config`` text: ``about`` (run id, study, cell, ...) then the resolved config, as Markdown."""
    lines = [f"- **{k}**: `{v}`" for k, v in about.items()]
    body = json.dumps(dict(config), indent=2, sort_keys=True)
    return "\n".join(lines) + "\n\n" + "\n".join("    " + line for line in body.splitlines())


def clear_events(folder: Path) -> None:
    """Remove the TensorBoard event files in ``folder`` (nothing else)."""
    for path in folder.glob(EVENT_FILES):
        if path.is_file():
            path.unlink()


# -- live, as a run trains ----------------------------------------------------------------------------------
class TensorBoardRecorder:
    """An :class:`agent.train.Recorder` that forwards every call to ``recorder`` (the run's journal and
    database come first, always) and writes its evaluations and metrics to TensorBoard events in ``folder``.

    ``resume_frame``: the frame of the checkpoint the run resumes from; the events written after it by
    the interrupted process are hidden (TensorBoard's purge), those up to it stay. None: a new attempt,
    whose folder starts empty. Writing events never fails the run: the first error is reported on
    stderr and the run goes on without them (``study export tensorboard`` rebuilds them from the database).
    """

    def __init__(self, recorder, folder: str | Path, *, resume_frame: int | None = None, text: str | None = None):
        writer_class = summary_writer()
        self.recorder, self.folder = recorder, Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        if resume_frame is None:
            clear_events(self.folder)
        self.writer = writer_class(str(self.folder), purge_step=None if resume_frame is None else resume_frame + 1)
        if text is not None:
            self._write(lambda: self.writer.add_text(CONFIG_TAG, text, 0))

    def evaluation(self, frame: int, returns: Sequence[float], lengths: Sequence[int]) -> None:
        self.recorder.evaluation(frame, returns, lengths)
        self._scalars(frame, eval_scalars(returns, lengths))

    def metrics(self, frame: int, values: Mapping[str, float]) -> None:
        self.recorder.metrics(frame, values)
        self._scalars(frame, {metric_tag(k): float(v) for k, v in values.items()})

    def schedule(self, step: int, op: str) -> None:
        self.recorder.schedule(step, op)

    def checkpoint(self, frame: int, step: int, path: str) -> None:
        self.recorder.checkpoint(frame, step, path)
        self._write(self.writer.flush)  # what the checkpoint holds is on disk in TensorBoard too

    def __getattr__(self, name: str):  # the rest of the wrapped recorder (probe, finish, attempt, ...)
        return getattr(self.recorder, name)

    def close(self) -> None:
        if self.writer is not None:
            with contextlib.suppress(Exception):
                self.writer.close()
            self.writer = None

    def _scalars(self, frame: int, values: Mapping[str, float]) -> None:
        def write():
            for tag, value in values.items():
                self.writer.add_scalar(tag, value, int(frame))

        self._write(write)

    def _write(self, action) -> None:
        if self.writer is None:
            return
        try:
            action()
        except Exception as e:  # noqa: BLE001 - the journal holds every result; events are a view of them
            print(f"augstudy: TensorBoard events in {self.folder} stopped ({type(e).__name__}: {e}); the run goes "
                  "on; `study export tensorboard` writes them from the database", file=sys.stderr)
            self.close()


@contextlib.contextmanager
def live(recorder, run_dir: str | Path, *, enabled: bool, run_id: str, config: Mapping[str, Any],
         checkpoint=None) -> Iterator[Any]:
    """``recorder``, teed to TensorBoard events in ``<run_dir>/tensorboard/`` when ``enabled``. ``checkpoint``
    (an ``agent.checkpoint.Checkpoint``) says whether the run resumes, and from which frame."""
    if not enabled:
        yield recorder
        return
    info = checkpoint.info() if checkpoint is not None and checkpoint.path.exists() else None
    resume = None if info is None else int(info["frame"])
    text = None if resume is not None else config_text(config, {"run_id": run_id})
    tee = TensorBoardRecorder(recorder, Path(run_dir) / FOLDER, resume_frame=resume, text=text)
    try:
        yield tee
    finally:
        tee.close()


# -- from the database ---------------------------------------------------------------------------------------
@dataclasses.dataclass
class Exported:
    study: str
    folder: Path
    runs: int = 0
    """Runs written (one TensorBoard run each)."""
    empty: int = 0
    """Runs left out: no evaluation or metric yet."""
    scalars: int = 0


def run_folder(out: str | Path, study: str, cell: str, task: str, seed: int) -> Path:
    """``out/<study>/<cell>/<task>/seed<k>``, each part one folder name by :func:`study.names.path_part`."""
    from study.names import check_study_name, inside, path_part

    check_study_name(study, "study")
    folder = Path(out) / study / path_part(cell) / path_part(task) / f"seed{int(seed)}"
    if inside(out, folder) is None:  # path_part never gives a separator or '..'; kept as the last guard
        raise EnvironmentSetupError(f"{folder}: outside {out}")
    return folder


def export(store, study: str, out: str | Path) -> Exported:
    """Write every run of ``study`` (its current attempt) to ``out/<study>/<cell>/<task>/seed<k>/``; a run
    exported before has its events replaced. Raise a one-line error for an unknown study."""
    from study.errors import ConfigError
    from study.names import check_study_name
    from study.store import reading

    known = store.studies()
    if study not in known:
        raise ConfigError(f"no study {study!r} in {store.url}; studies there: {', '.join(known) or '(none)'}")
    check_study_name(study, f"study {study!r} in {store.url}")
    writer_class = summary_writer()
    from torch.utils.tensorboard.summary import hparams

    runs = reading.runs(store, study)
    episodes = reading.episodes(store, study)
    metrics = reading.train_metrics(store, study, None)
    evals = {rid: group for rid, group in episodes.groupby("run_id", sort=False)}
    trains = {rid: group for rid, group in metrics.groupby("run_id", sort=False)}
    report = Exported(study=study, folder=Path(out) / study)
    for run in runs.itertuples(index=False):
        run_evals, run_metrics = evals.get(run.run_id), trains.get(run.run_id)
        if run_evals is None and run_metrics is None:
            report.empty += 1
            continue
        folder = run_folder(out, study, run.cell, run.task, run.seed)
        folder.mkdir(parents=True, exist_ok=True)
        clear_events(folder)
        writer = writer_class(str(folder))
        try:
            about = {"run_id": run.run_id, "study": study, "cell": run.cell, "task": run.task,
                     "seed": int(run.seed), "status": run.status, "attempt": int(run.attempt)}
            writer.add_text(CONFIG_TAG, config_text(run.config, about), 0)
            final = float("nan")
            for frame, group in ([] if run_evals is None else run_evals.groupby("frame", sort=True)):
                values = eval_scalars(group["return"].astype(float).tolist(), group["length"].tolist())
                for tag, value in values.items():
                    writer.add_scalar(tag, value, int(frame))
                report.scalars += len(values)
                final = values["eval/return_mean"]
            if run_metrics is not None:
                for name, value, frame in zip(run_metrics["name"], run_metrics["value"], run_metrics["frame"],
                                              strict=True):
                    writer.add_scalar(metric_tag(name), float("nan") if value is None else float(value), int(frame))
                report.scalars += len(run_metrics)
            # The HParams tab: one row per run, cell, task and seed as columns, its last evaluation as the metric.
            for summary in hparams({k: about[k] for k in ("study", "cell", "task", "seed", "status")},
                                   {"eval/return_mean": final}):
                writer.file_writer.add_summary(summary)
        finally:
            writer.close()
        report.runs += 1
    return report


__all__ = ["CONFIG_TAG", "FOLDER", "INSTALL", "Exported", "TensorBoardRecorder", "eval_scalars", "export", "live",
           "metric_tag", "require", "run_folder"]
