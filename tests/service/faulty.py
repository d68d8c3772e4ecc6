"""Worker targets that misbehave on purpose (importable: workers are spawned)."""

from __future__ import annotations

import json
import os
import time

from caldoe.service.jobs.worker import run_item


def crash_or_hang(
    action: str,
    request_json: str,
    time_limit_s: float | None,
    compiled: bool = False,
    max_work: float | None = None,
    progress: object = None,
) -> tuple[bool, str]:
    tag = json.loads(request_json).get("tag")
    if tag == "crash":
        os._exit(3)
    if tag == "hang":
        time.sleep(3600)
    if tag == "slow":  # a well-behaved item that takes its time
        time.sleep(float(json.loads(request_json).get("seconds", 1.0)))
    return run_item(action, json.dumps({"study": "precalibration"}), time_limit_s, compiled)
