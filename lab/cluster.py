"""Trials run in parallel on Dask distributed, each result cached by its config hash.

Dask distributed, not Ray: its local cluster is a few Python processes that start in a second and
need no daemon, object store or shared memory of their own, which matters on a two-core machine
where every core should run physics; the same `Client` takes a real cluster's scheduler address.
Workers run one trial at a time (one thread each): a trial is CPU-bound Python and pybullet.

The cache is one JSON file per trial under `<out>/cache/`, named by the trial's config hash (the
resolved compose, the vehicle file's text and the code's sources): an interrupted or repeated
experiment resumes and runs only what is missing, and a changed code runs everything again.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from tqdm import tqdm

from lab.trials import Job, run_job


class Runner:
    def __init__(self, out: Path, jobs: int | None = None, address: str | None = None) -> None:
        from distributed import Client, LocalCluster

        self.cache_dir = out / "cache"
        self.cache_dir.mkdir(parents=True, exist_ok=True)
        if address is not None:
            self.cluster = None
            self.client = Client(address)
        else:
            self.cluster = LocalCluster(
                n_workers=jobs or os.cpu_count() or 1,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            self.client = Client(self.cluster)
        self.ran = 0
        self.cached = 0

    def _cached(self, job: Job) -> dict[str, Any] | None:
        path = self.cache_dir / f"{job.key}.json"
        return json.loads(path.read_text()) if path.is_file() else None

    def run(self, jobs: Iterable[Job], label: str) -> list[dict[str, Any]]:
        """Every job's result, in order; cached ones without running, the rest on the cluster with a
        progress bar (count, rate and ETA) on stderr."""
        from distributed import as_completed

        jobs = list(jobs)
        results: list[dict[str, Any] | None] = [self._cached(j) for j in jobs]
        todo = [i for i, r in enumerate(results) if r is None]
        self.cached += len(jobs) - len(todo)
        if todo:
            futures = {self.client.submit(run_job, jobs[i], key=f"trial-{jobs[i].key}", pure=False): i for i in todo}
            with tqdm(total=len(todo), desc=label, unit="trial", dynamic_ncols=True) as bar:
                for future in as_completed(futures):
                    i = futures[future]
                    result = future.result()
                    (self.cache_dir / f"{jobs[i].key}.json").write_text(json.dumps(result) + "\n")
                    results[i] = result
                    self.ran += 1
                    bar.set_postfix_str(f"{result['name']}: {'climbed' if result['climbed'] else 'failed'}")
                    bar.update()
        return results  # type: ignore[return-value]

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()
