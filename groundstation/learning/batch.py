"""Learning from many demonstration files at once: one job per file, run here, on local processes or on a Dask
cluster, one JSON object per flight.

* :func:`expand_inputs` turns the files and directories given into the files to learn (a directory gives every
  ``.csv``, ``.tlog``, ``.bin``, ``.log`` and ``.ulg`` directly in it, sorted) and the ones refused up front;
* :func:`learn_any` learns one file in the frame :func:`~groundstation.ingest.frame.choose_frame` picks, with
  that frame's settings (:func:`~groundstation.learning.pipeline.learn_file`), every flight or one;
* :func:`learn_job` is the same as a plain picklable function of a :class:`LearnJob` returning a
  :class:`FileOutcome` (the JSON lines, or the file's one-line refusal): what a worker process or a Dask
  worker runs;
* :func:`run_jobs` runs jobs serially, on a local process pool or on the Dask scheduler at an address, calls
  back as each file is done, and returns the outcomes in the order of the jobs (so a batch's output does not
  depend on how it was run).

A file is one job (its flights are learned one after the other by that job): a log is read once.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

from groundstation.frames import FRAME_3D, PLANAR, Frame
from groundstation.ingest.errors import DemoFormatError
from groundstation.ingest.flights import load_flights
from groundstation.ingest.frame import choose_frame
from groundstation.ingest.track import Demonstration
from groundstation.learning.pipeline import LearnResult, LearnSettings, learn_demonstration

LOG_SUFFIXES = (".csv", ".tlog", ".bin", ".log", ".ulg")
"""Files a directory given to ``gcs learn`` contributes."""

ProgressFn = Callable[[int, int, float], None]


@dataclass(frozen=True)
class LearnJob:
    """One file to learn, with everything that determines the result (picklable, sent to workers as is)."""

    path: str
    frame: str | None = None
    """``"planar"``, ``"3d"`` or None (chosen per file, :mod:`groundstation.ingest.frame`)."""
    flight: int | None = None
    """1-based flight to learn, None for every flight."""
    settings: tuple[LearnSettings, ...] = field(
        default_factory=lambda: (LearnSettings.for_frame(PLANAR), LearnSettings.for_frame(FRAME_3D))
    )
    """The settings of each frame (the one of the file's frame is used)."""

    def settings_for(self, frame: Frame) -> LearnSettings:
        """The settings of ``frame``."""
        return next(s for s in self.settings if s.frame is frame)


@dataclass(frozen=True)
class FileOutcome:
    """What one job gave: one JSON object per flight learned, or the file's one-line refusal."""

    path: str
    lines: tuple[dict, ...] = ()
    refusal: str | None = None
    wall_s: float = 0.0

    @property
    def observations(self) -> int:
        """Observations learned from, over the file's flights."""
        return sum(int(line["observations"]) for line in self.lines)


@dataclass(frozen=True)
class Learned:
    """The results of one file in-process (for ``--rrd`` and ``--out``, which need more than the JSON)."""

    frame: Frame
    results: tuple[LearnResult, ...]


def expand_inputs(paths: Iterable[str | Path]) -> tuple[list[Path], list[str]]:
    """Files to learn from the files and directories given, and one-line refusals for those that give none."""
    files: list[Path] = []
    refused: list[str] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in LOG_SUFFIXES)
            if not found:
                refused.append(f"{p}: no {', '.join(LOG_SUFFIXES)} files in this directory")
            files += found
        elif p.is_file():
            files.append(p)
        else:
            refused.append(f"{p}: no such file or directory")
    seen: set[Path] = set()
    unique = []
    for f in files:  # a file named twice (or given and inside a directory given) is learned once
        key = f.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(f)
    return unique, refused


def load_job(job: LearnJob) -> tuple[Frame, list[Demonstration], float]:
    """The frame and flights of one file (every flight or ``job.flight``) and the seconds it took to read them;
    :class:`DemoFormatError` when it cannot be learned."""
    path = Path(job.path)
    t0 = time.perf_counter()
    choice = choose_frame(path, job.frame)
    settings = job.settings_for(choice.frame)
    try:
        demos = load_flights(path, choice.frame, settings.ingest(), flight=job.flight, streams=choice.streams)
    except DemoFormatError as exc:
        if choice.refusal_3d is None:
            raise
        # the planar reader's reason first, as before; the 3-D reader's says more about a flight log
        raise DemoFormatError(
            path, exc.line, f"{exc.problem} (read as a 3-D log: {choice.refusal_3d.problem})"
        ) from None
    return choice.frame, demos, time.perf_counter() - t0


def learn_any(job: LearnJob, progress: ProgressFn | None = None) -> Learned:
    """Learn one file in its frame (module docstring); :class:`DemoFormatError` when it cannot be learned. The
    ingest time of each flight includes its share of the frame choice (which may read the whole log)."""
    frame, demos, read_s = load_job(job)
    settings = job.settings_for(frame)
    ingest_s = read_s / len(demos)
    return Learned(frame, tuple(learn_demonstration(d, settings, progress=progress, ingest_s=ingest_s) for d in demos))


@dataclass(frozen=True)
class LoadedFile:
    """One file read (not learned): its frame and flights, or its one-line refusal."""

    path: str
    frame: Frame | None = None
    demos: tuple[Demonstration, ...] = ()
    refusal: str | None = None


def load_file(job: LearnJob) -> LoadedFile:
    """:func:`load_job` with a refusal caught as the outcome's one line (what workers run for ``--joint``)."""
    try:
        frame, demos, _ = load_job(job)
    except DemoFormatError as exc:
        return LoadedFile(job.path, refusal=str(exc))
    return LoadedFile(job.path, frame, tuple(demos))


def load_files(jobs: Sequence[LearnJob], workers: int = 1) -> list[LoadedFile]:
    """Read ``jobs`` (serially, or on ``workers`` local processes), in the order of ``jobs``."""
    if workers <= 1 or len(jobs) <= 1:
        return [load_file(job) for job in jobs]
    with ProcessPoolExecutor(
        max_workers=min(workers, len(jobs)), mp_context=get_context("spawn"), initializer=_single_threaded_worker
    ) as pool:
        return list(pool.map(load_file, jobs))


def learn_job(job: LearnJob) -> FileOutcome:
    """:func:`learn_any` as JSON lines, a refusal caught as the outcome's one line (what workers run)."""
    t0 = time.perf_counter()
    try:
        learned = learn_any(job)
    except DemoFormatError as exc:
        return FileOutcome(job.path, refusal=str(exc), wall_s=time.perf_counter() - t0)
    except Exception as exc:  # noqa: BLE001 - one file's unforeseen failure must not end the others' batch
        reason = f"{job.path}: cannot learn: {type(exc).__name__}: {exc} (unexpected; please report it)"
        return FileOutcome(job.path, refusal=" ".join(reason.split()), wall_s=time.perf_counter() - t0)
    lines = tuple(r.as_json_line() for r in learned.results)
    return FileOutcome(job.path, lines=lines, wall_s=time.perf_counter() - t0)


def _single_threaded_worker() -> None:
    """Pool initialiser: one OpenMP thread per worker process (the workers already use the cores)."""
    os.environ["OMP_NUM_THREADS"] = "1"


DoneFn = Callable[[int, FileOutcome], None]


def run_jobs(
    jobs: Sequence[LearnJob], workers: int = 1, scheduler: str | None = None, on_done: DoneFn | None = None
) -> list[FileOutcome]:
    """Run ``jobs`` (serially, on ``workers`` local processes, or on the Dask scheduler at ``scheduler``),
    calling ``on_done(index, outcome)`` as each finishes; the outcomes in the order of ``jobs``.

    A scheduler that cannot be reached raises :class:`OSError` (``gcs learn``: exit 1)."""
    done: dict[int, FileOutcome] = {}

    def finish(index: int, outcome: FileOutcome) -> None:
        done[index] = outcome
        if on_done is not None:
            on_done(index, outcome)

    if scheduler is not None:
        _run_on_dask(jobs, scheduler, finish)
    elif workers <= 1 or len(jobs) <= 1:
        for k, job in enumerate(jobs):
            finish(k, learn_job(job))
    else:
        with ProcessPoolExecutor(
            max_workers=min(workers, len(jobs)), mp_context=get_context("spawn"), initializer=_single_threaded_worker
        ) as pool:
            futures = {pool.submit(learn_job, job): k for k, job in enumerate(jobs)}
            for fut in as_completed(futures):
                finish(futures[fut], fut.result())
    return [done[k] for k in range(len(jobs))]


def _run_on_dask(
    jobs: Sequence[LearnJob], address: str, finish: Callable[[int, FileOutcome], None], timeout_s: float = 10.0
) -> None:
    """The jobs as tasks on a ``dask.distributed`` cluster (each job one task; ``pure=False``: always run)."""
    from distributed import Client
    from distributed import as_completed as dask_completed

    try:
        client = Client(address, timeout=timeout_s)
    except (OSError, TimeoutError) as exc:
        raise OSError(f"cannot reach the Dask scheduler at {address}: {exc}") from exc
    with client:
        futures = client.map(learn_job, list(jobs), pure=False)
        index = {fut.key: k for k, fut in enumerate(futures)}
        for fut in dask_completed(futures):
            finish(index[fut.key], fut.result())
