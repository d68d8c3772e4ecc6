"""The ``caldoe`` command line.

::

    caldoe analyze FILE [--format json|table]    analyze a request file (- reads stdin)
    caldoe optimize FILE [--format json|table]   optimize its set-up

Exit status: 0 on an answer (an infeasible lab is an answer, with its status), 2 when the
request is refused (each offending field and rule on standard error).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

from service import actions, tables

EXIT_OK = 0
EXIT_BAD_INPUT = 2


def _read(path: str) -> Any:
    try:
        if path == "-":
            text = sys.stdin.read()
        else:
            with open(path, encoding="utf-8") as fh:
                text = fh.read()
    except OSError as exc:
        raise actions.RequestError(
            [{"loc": ["file"], "msg": f"cannot read {path}: {exc.strerror}", "type": "os_error"}]
        ) from exc
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise actions.RequestError(
            [
                {
                    "loc": ["body"],
                    "msg": f"malformed JSON: {exc.msg} at line {exc.lineno} column {exc.colno}",
                    "type": "json_invalid",
                }
            ]
        ) from exc


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="caldoe", description="Experiment-design optimizer for robot-calibration metrology."
    )
    sub = p.add_subparsers(dest="command", required=True)
    for name, text in (
        ("analyze", "predict the estimation errors of a set-up"),
        ("optimize", "find the set-up with the smallest estimation errors"),
    ):
        c = sub.add_parser(name, help=text, description=text)
        c.add_argument("file", help="request JSON file, or - for standard input")
        c.add_argument("--format", choices=("json", "table"), default="json")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        response = actions.run(_read(args.file), args.command)
    except actions.RequestError as exc:
        for e in exc.errors:
            loc = ".".join(str(x) for x in e["loc"]) or "request"
            print(f"caldoe: {loc}: {e['msg']}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.format == "json":
        print(response.model_dump_json(indent=2))
    elif args.command == "optimize":
        print(tables.optimize_table(response))  # type: ignore[arg-type]
    else:
        print(tables.analysis_table(response))
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
