"""Settings of the REST app: where the job store lives and how much work one request may ask for."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from hexlab.scenario import MAX_STEPS


@dataclass(frozen=True)
class Settings:
    """Limits and resources of one :func:`server.api.create_app` instance.

    ``max_sync_steps`` bounds ``POST /simulate`` (larger runs go through ``/jobs``);
    ``max_job_steps`` bounds each scenario of a job; ``max_items_per_job`` bounds a batch or the
    cartesian product of a sweep; ``max_queue`` is how many jobs may be queued or running at once
    (one more is answered 429); ``workers`` is the size of the process pool that runs job items;
    ``sync_concurrency`` is how many ``/simulate`` runs may execute at once in the thread pool.
    """

    data_dir: Path = field(default_factory=lambda: Path("data"))
    max_sync_steps: int = 4000
    max_job_steps: int = MAX_STEPS
    max_items_per_job: int = 200
    max_queue: int = 8
    workers: int = 2
    sync_concurrency: int = 2
    lab_url: str | None = None
    start_method: str = "forkserver"
    """``forkserver`` (default: workers fork from a clean, preloaded server process) or ``spawn``."""
    shutdown_grace_s: float = 5.0
    """On shutdown, how long running items may take to finish before their workers are terminated."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "data_dir", Path(self.data_dir))
        for name in ("max_sync_steps", "max_job_steps", "max_items_per_job", "max_queue", "workers",
                     "sync_concurrency"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"Settings.{name} must be at least 1, got {getattr(self, name)}")
        if self.start_method not in ("forkserver", "spawn"):
            raise ValueError(f"Settings.start_method must be 'forkserver' or 'spawn', got {self.start_method!r}")
