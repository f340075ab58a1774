"""Executors that score a batch of candidates: in this process, in local processes, or on Dask.

A candidate crosses to a worker as its refined instances' arrays (species (m,), scales (m, 2)),
never as a Scene: each worker builds its own site, StaticScene and Evaluator once from an
:class:`EvaluationJob` (the site file, lot and configuration, the viewpoints, the prior scene's
arrays) and checks that it stands on the same site as the caller (the job's ``fingerprint``: the
site file's SHA-256, the lot, the site configuration and the raster grid). A candidate's metrics
depend only on the candidate, so every executor and worker count gives the same numbers, in the
order of the candidates.

- ``serial``: one Evaluator in this process.
- ``processes``: a :class:`concurrent.futures.ProcessPoolExecutor` of ``workers`` processes
  (default: every core), started with ``forkserver`` so that no thread or lock state of the
  caller is copied; each worker builds its Evaluator in the pool's initializer.
- ``dask``: a ``distributed`` LocalCluster of ``workers`` single-threaded processes, or the
  running scheduler at ``scheduler``; the job is sent once to every worker and the Evaluator built
  on first use and kept per job.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import multiprocessing
import os
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from greenscapes.config import SiteConfig
from greenscapes.errors import ConfigError
from greenscapes.evaluate import Evaluator, EvaluatorConfig
from greenscapes.optimize.encoding import Decoded
from greenscapes.scene import Scene, StaticScene
from greenscapes.viewpoint import Viewpoints

EXECUTORS: tuple[str, ...] = ("serial", "processes", "dask")


@dataclass(frozen=True)
class EvaluationJob:
    """What a worker needs to score candidates of one prior on one site (picklable).

    Attributes
    ----------
    site_path, lot, site_config
        How :func:`greenscapes.pipeline.load_site` loads the site (``site_path`` None: the demo;
        ``site_config`` the :class:`SiteConfig` fields, as plain values so that the job pickles).
    evaluator_config
        The Evaluator's configuration.
    viewpoints
        The viewpoints the prior was scored from.
    prior
        The prior scene's arrays: ``xy_m``, ``cls``, ``species``, ``z0``, ``scale``, ``existing``.
    index
        (m,) the refined instances.
    fingerprint
        The caller's :attr:`Evaluator.fingerprint <greenscapes.evaluate.Evaluator.fingerprint>`.
    """

    site_path: str | None
    lot: str | None
    site_config: dict[str, Any]
    evaluator_config: EvaluatorConfig
    viewpoints: Viewpoints
    prior: dict[str, np.ndarray]
    index: np.ndarray
    fingerprint: str

    @classmethod
    def of(
        cls,
        prior: Scene,
        site_path: Path | None,
        lot: str | None,
        site_config: SiteConfig,
        evaluator_config: EvaluatorConfig,
        index: np.ndarray,
        fingerprint: str,
    ) -> EvaluationJob:
        """The job of a prior scene loaded from ``site_path`` / ``lot`` / ``site_config``."""
        arrays = {k: getattr(prior, k) for k in ("xy_m", "cls", "species", "z0", "scale", "existing")}
        values = {f.name: getattr(site_config, f.name) for f in dataclasses.fields(site_config)}
        fields = {k: dict(v) if isinstance(v, Mapping) else v for k, v in values.items()}
        path = None if site_path is None else str(site_path)
        viewpoints = prior.static.viewpoints
        return cls(path, lot, fields, evaluator_config, viewpoints, arrays, np.asarray(index), fingerprint)


@cache
def _blas_controller() -> Any:
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def one_blas_thread() -> Any:
    """A context in which BLAS runs on one thread: a candidate's numbers then do not depend on the
    machine, the process or the environment (threaded reductions change their last digits), and
    workers do not oversubscribe the cores."""
    return _blas_controller().limit(limits=1, user_api="blas")


class _Worker:
    """A worker's own site, Evaluator and prior scene, built once from a job."""

    def __init__(self, job: EvaluationJob) -> None:
        from greenscapes.pipeline.site import load_site
        from greenscapes.plants.species import load_library

        path = None if job.site_path is None else Path(job.site_path)
        loaded = load_site(path, job.lot, SiteConfig(**job.site_config))
        static = StaticScene(loaded.site, loaded.masks, job.viewpoints, load_library())
        with one_blas_thread():
            self.evaluator = Evaluator(static, job.evaluator_config)
        if self.evaluator.fingerprint != job.fingerprint:
            raise ConfigError(f"a worker loaded another site than the caller's ({loaded.site.source}, "
                              f"{loaded.site.lot_id}): its file or configuration differs")  # fmt: skip
        self.prior = Scene(static=static, **job.prior)
        self.index = job.index
        with one_blas_thread():
            self.evaluator.anchor(self.prior)

    def values(self, species: np.ndarray, scale: np.ndarray) -> dict[str, float | None]:
        """The metrics of the prior with the refined instances' species and scales replaced."""
        full_species, full_scale = self.prior.species.copy(), self.prior.scale.copy()
        full_species[self.index], full_scale[self.index] = species, scale
        with one_blas_thread():
            return self.evaluator.values(self.prior.substituted(full_species, full_scale))


class Executor(Protocol):
    """Scores a batch of candidates, in order."""

    def evaluate(self, candidates: Sequence[Decoded]) -> list[dict[str, float | None]]: ...

    def close(self) -> None: ...


class SerialExecutor:
    """Every candidate in this process."""

    def __init__(self, job: EvaluationJob) -> None:
        self._worker = _Worker(job)

    def evaluate(self, candidates: Sequence[Decoded]) -> list[dict[str, float | None]]:
        return [self._worker.values(c.species, c.scale) for c in candidates]

    def close(self) -> None:
        """Nothing to release."""


_PROCESS_WORKER: _Worker | None = None


def _init_process(job: EvaluationJob) -> None:
    global _PROCESS_WORKER
    with one_blas_thread():
        _PROCESS_WORKER = _Worker(job)


def _process_values(candidate: tuple[np.ndarray, np.ndarray]) -> dict[str, float | None]:
    assert _PROCESS_WORKER is not None, "the pool's initializer builds the worker"
    return _PROCESS_WORKER.values(*candidate)


class ProcessExecutor:
    """Candidates spread over local worker processes (each with its own Evaluator)."""

    def __init__(self, job: EvaluationJob, workers: int | None = None) -> None:
        self.workers = workers or os.cpu_count() or 1
        context = multiprocessing.get_context("forkserver")
        self._pool = ProcessPoolExecutor(self.workers, mp_context=context, initializer=_init_process,
                                         initargs=(job,))  # fmt: skip

    def evaluate(self, candidates: Sequence[Decoded]) -> list[dict[str, float | None]]:
        chunk = max(1, math.ceil(len(candidates) / self.workers))
        return list(
            self._pool.map(_process_values, [(c.species, c.scale) for c in candidates], chunksize=chunk)
        )

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


_DASK_WORKERS: dict[str, _Worker] = {}


def _dask_values(candidate: tuple[np.ndarray, np.ndarray], job: EvaluationJob) -> dict[str, float | None]:
    key = job.fingerprint + hashlib.sha256(np.ascontiguousarray(job.prior["species"]).tobytes()).hexdigest()
    if key not in _DASK_WORKERS:
        _DASK_WORKERS[key] = _Worker(job)
    return _DASK_WORKERS[key].values(*candidate)


#: The ``distributed`` settings of the project's own LocalClusters (a running scheduler keeps its
#: own), measured with ``benchmarks/bench_batch.py --skip-refine`` (placement, 34 lots, 2 workers):
#:
#: - The nanny starts each worker with ``MALLOC_TRIM_THRESHOLD_=65536``, which fixes glibc's
#:   thresholds, so every raster of a lot is mmapped afresh and faulted in page by page: the lots
#:   took twice their time in a plain process (4.5–4.9 s against 2.2–2.3 s, summed); the worker
#:   keeps the nanny's one-thread settings for the BLAS and OpenMP, without it.
#: - The lots (and a generation's candidates) are independent root tasks. With the scheduler's
#:   default queuing (worker-saturation 1.1: one task per single-threaded worker) a worker waits a
#:   round trip to the scheduler between two of them (0.2-0.3 s per worker over the 34 lots).
#:   Without queuing (inf) every task is assigned at once, by count, and work stealing, which
#:   sees one mean duration for them all, does not even out lots of 0.02-0.7 s: one worker
#:   finished 0.5 s before the other. With 2.0 a worker holds one task running and the next one
#:   ready, taken in priority order (the batch's: largest lot first): the lots' wall 1.44-1.69 s
#:   with inf, 1.40-1.63 s with 2.0, the two workers' compute within 0.15 s of each other. The
#:   workers' statistical profiler samples every thread's stack each 10 ms, under the GIL: the
#:   lots' wall 3.40 s with it, 2.95 s without (both with queuing, before the lots' windows
#:   pickled as one WKB array).
#: - The event loops' periodic work (the loop-latency tick every 20 ms, the system monitor every
#:   0.5 s, the nanny's memory monitor every 0.1 s) runs on the same two cores as the lots: one
#:   worker's process spent 3.3–3.4 s of CPU on the 33 lots with the defaults, 2.5–3.1 s with a
#:   1 s tick, a 5 s system monitor and a 1 s memory monitor (2.9–3.4 s in a plain process,
#:   measured beside a test run).
#: - Workers started by the forkserver end with ``os._exit`` once closed, where spawned ones
#:   finalise an interpreter holding the whole pipeline (about 1,500 modules): the cluster's close
#:   took 0.57 s, with the forkserver 0.06 s. Where the platform has no forkserver, distributed's
#:   default (spawn) stays.
LOCAL_CLUSTER_CONFIG: dict[str, Any] = {
    "distributed.nanny.pre-spawn-environ": {
        "OMP_NUM_THREADS": 1,
        "MKL_NUM_THREADS": 1,
        "OPENBLAS_NUM_THREADS": 1,
    },
    "distributed.scheduler.worker-saturation": 2.0,
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}
if "forkserver" in multiprocessing.get_all_start_methods():
    LOCAL_CLUSTER_CONFIG["distributed.worker.multiprocessing-method"] = "forkserver"


def local_cluster(workers: int | None, dashboard_address: str | None) -> Any:
    """A ``distributed`` LocalCluster of ``workers`` single-threaded processes (None: one per core)
    with :data:`LOCAL_CLUSTER_CONFIG`; ``dashboard_address`` None serves no dashboard."""
    import dask
    from distributed import LocalCluster

    with dask.config.set(LOCAL_CLUSTER_CONFIG):
        return LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                            dashboard_address=dashboard_address)  # fmt: skip


class DaskExecutor:
    """Candidates on a Dask cluster: a LocalCluster of ``workers`` processes, or ``scheduler``."""

    def __init__(self, job: EvaluationJob, workers: int | None = None, scheduler: str | None = None) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise ConfigError(
                "--executor dask needs the dask extra: pip install 'greenscapes[dask]'"
            ) from None
        self._cluster = None
        try:
            if scheduler is None:
                self._cluster = local_cluster(workers, dashboard_address=None)
                self.client = Client(self._cluster)
            else:
                self.client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({exc})") from None
        self._job = self.client.scatter(job, broadcast=True)

    def evaluate(self, candidates: Sequence[Decoded]) -> list[dict[str, float | None]]:
        futures = self.client.map(_dask_values, [(c.species, c.scale) for c in candidates], job=self._job,
                                  pure=False)  # fmt: skip
        return list(self.client.gather(futures))

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(
    kind: str, job: EvaluationJob, workers: int | None = None, scheduler: str | None = None
) -> Executor:
    """An executor by name (:data:`EXECUTORS`)."""
    if kind == "serial":
        return SerialExecutor(job)
    if kind == "processes":
        return ProcessExecutor(job, workers)
    if kind == "dask":
        return DaskExecutor(job, workers, scheduler)
    raise ConfigError(f"--executor {kind!r}: choose one of {', '.join(EXECUTORS)}")


def job_record(job: EvaluationJob) -> dict[str, Any]:
    """The job's configuration as JSON (for manifests and resume checks)."""
    return {"site_path": job.site_path, "lot": job.lot, "site_config": job.site_config,
            "fingerprint": job.fingerprint, "refined": len(job.index)}  # fmt: skip
