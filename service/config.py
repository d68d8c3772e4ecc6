"""Service configuration: environment variables with the ``CALDOE_`` prefix.

Every number here is a documented limit; the README lists them.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict


def _default_workers() -> int:
    return max(
        1,
        len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1),
    )


class Settings(BaseSettings):
    """How the service runs.  ``CALDOE_API_KEYS=key1,key2`` turns on authentication."""

    model_config = SettingsConfigDict(env_prefix="CALDOE_", extra="ignore")

    host: str = Field("127.0.0.1", description="Address to bind.")
    port: int = Field(8000, ge=0, le=65535, description="Port to bind.")
    db_path: Path = Field(
        Path("caldoe-data/caldoe.sqlite"),
        description="SQLite job store (created with its folder; WAL mode).",
    )
    api_keys: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Accepted API keys, comma separated. With none the "
        "service binds to localhost only.",
    )
    workers: int = Field(
        default_factory=_default_workers,
        ge=1,
        le=256,
        description="Worker processes of the local pool (default: the CPUs).",
    )
    http_workers: int = Field(
        1,
        ge=1,
        le=64,
        description="uvicorn processes serving HTTP (default 1: the heavy work runs in "
        "worker processes, and one process starts on a busy machine, where several may miss "
        "uvicorn's start-up health check).  Each runs its own dispatcher and solver slots.",
    )
    dask_scheduler: str | None = Field(
        None,
        description="tcp://host:port of an existing Dask "
        "scheduler: batch items then run on that cluster.",
    )
    compile_nlp: bool = Field(
        True,
        description="Compile the small design NLPs to C (needs a C compiler; cached in "
        "CALDOE_CACHE_DIR): a start runs about twice as fast.  The first use of a structure "
        "starts the build in the background and is served interpreted meanwhile.",
    )
    warm: bool = Field(
        True,
        description="At start-up, build each study's default design NLP in a low-priority "
        "background process, so their compiled libraries are ready for the first requests.",
    )
    max_body_bytes: int = Field(5_000_000, ge=1_000, description="Largest request body, bytes.")
    max_batch_items: int = Field(10_000, ge=1, description="Most requests in one batch job.")
    max_concurrent_solves: int = Field(
        default_factory=_default_workers,
        ge=1,
        le=64,
        description="Heavy synchronous requests (optimize, Monte Carlo analyses, searches) "
        "served at once per HTTP process, each in a worker process of its own; more get 429 "
        "(default: the CPUs).",
    )
    max_concurrent_light: int = Field(
        default_factory=_default_workers,
        ge=1,
        le=64,
        description="Light synchronous requests (plain analyses, batched sweeps, figures) "
        "served at once per HTTP process, each in a worker process of its own with the same "
        "time limit and memory cap as a heavy one; more wait up to 2 s, then get 429 "
        "(default: the CPUs).",
    )
    worker_memory_mb: int = Field(
        1024,
        ge=64,
        description="Memory one request may add to its worker process, MiB (a data-segment "
        "cap above the loaded engine): a request that needs more fails with memory_limit "
        "(HTTP 413) instead of taking the machine.",
    )
    max_work: float = Field(
        5e7,
        gt=0,
        description="Largest work a request may ask for, in evaluated numbers (Monte Carlo "
        "samples x readings, candidates x parameters, targets x joints, ...): more is "
        "refused with 422 naming the field.",
    )
    job_retention_days: float = Field(
        30.0,
        gt=0,
        description="Finished jobs and their results are kept this long, then purged.",
    )
    max_jobs_in_flight: int = Field(
        50, ge=1, description="Unfinished jobs one API key may have at once (429 beyond)."
    )
    max_stored_bytes: int = Field(
        1_000_000_000,
        ge=1_000,
        description="Bytes of requests and results one API key may keep stored (413 beyond).",
    )
    docs_public: bool = Field(
        False,
        description="With API keys set: serve /docs, /redoc and /openapi.json without a key. "
        "Without keys they are always served.",
    )
    request_time_limit_s: float = Field(
        60.0, gt=0, description="Time limit of one synchronous request and of one batch item."
    )
    poll_interval_s: float = Field(
        0.05, gt=0, description="How often idle dispatchers look for queued items."
    )
    stop_grace_s: float = Field(
        10.0,
        ge=1,
        le=3600,
        description="Seconds from SIGTERM to exit: running synchronous requests answer "
        "with what they have by then (or 503 with Retry-After).",
    )

    @field_validator("api_keys", mode="before")
    @classmethod
    def _split(cls, v: object) -> object:
        if isinstance(v, str):
            return [k.strip() for k in v.split(",") if k.strip()]
        return v

    @property
    def auth_enabled(self) -> bool:
        return bool(self.api_keys)
