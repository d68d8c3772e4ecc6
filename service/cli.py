"""The ``caldoe`` command line.

::

    caldoe analyze FILE [--format json|table]    analyze a request file (- reads stdin)
    caldoe analyze NET.json --csv OBS.csv         adjust a network from its measured readings
    caldoe optimize FILE [--format json|table]   optimize its set-up
    caldoe serve [--host H] [--port P] [--db PATH] [--workers N]
    caldoe batch FILE [--out FILE] [--server URL [--api-key K] | --dask ADDRESS]
    caldoe schema {request,batch}                print a JSON Schema

Exit status: 0 on an answer (an infeasible lab is an answer, with its status), 2 when the
request is refused (each offending field and rule on standard error), 1 when a batch ran
but some items failed, 3 when a batch stopped with items left without a line (its Dask
cluster was away too long: standard error names them, and ``--resume`` finishes them),
141 when the reader of standard output went away (``caldoe schema request | head``), as a
shell reports SIGPIPE.  ``caldoe --version`` prints the version.
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import os
import sys
from collections.abc import Sequence
from typing import Any

import caldoe
from caldoe.service.problems import ExtraMissing, RequestError, require_dask

# Only the standard library and the light modules above load here: ``caldoe --help``,
# ``--version`` and an argument error must answer at once (tests/service/test_cli_cost.py).
# The engine (numpy, CasADi, scipy, cvxpy), pydantic's models, matplotlib and uvicorn are
# imported by the commands that use them.

EXIT_OK = 0
EXIT_ITEMS_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_UNFINISHED = 3
EXIT_NOT_CONVERGED = 4  # an adjustment answered, but it did not converge
EXIT_BROKEN_PIPE = 141  # as a shell reports a process ended by SIGPIPE (128 + 13)


#: The largest request or batch file read (a larger one is refused before it is read whole).
MAX_FILE_BYTES = 200_000_000


def _file_error(msg: str, kind: str) -> RequestError:
    return RequestError([{"loc": ["file"], "msg": msg, "type": kind}])


def _read_text(path: str) -> str:
    try:
        if path == "-":
            stdin = getattr(sys.stdin, "buffer", None)  # a text-only stream in tests
            raw = (
                stdin.read(MAX_FILE_BYTES + 1)
                if stdin is not None
                else sys.stdin.read(MAX_FILE_BYTES + 1).encode()
            )
        else:
            with open(path, "rb") as fh:
                raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise _file_error(f"cannot read {path}: {exc.strerror}", "os_error") from exc
    if len(raw) > MAX_FILE_BYTES:
        raise _file_error(f"{path} is larger than {MAX_FILE_BYTES} bytes", "too_large")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _file_error(
            f"{path} is not a UTF-8 JSON text file (byte {exc.start} is not UTF-8)", "not_text"
        ) from exc


def _read(path: str) -> Any:
    text = _read_text(path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise RequestError(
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
    p.add_argument("--version", action="version", version=f"caldoe {caldoe.__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for name, text in (
        ("analyze", "predict the estimation errors of a set-up"),
        ("optimize", "find the set-up with the smallest estimation errors"),
        ("sweep", "the estimation errors over one set-up variable, or two on a grid"),
    ):
        c = sub.add_parser(name, help=text, description=text)
        c.add_argument("file", help="request JSON file, or - for standard input")
        c.add_argument("--format", choices=("json", "table"), default="json")
        if name == "analyze":
            c.add_argument(
                "--csv",
                metavar="FILE",
                help="a network's measured readings (station, target, face, hz_deg, v_deg, "
                "d_mm): read into the request's observations_csv",
            )
    s = sub.add_parser("serve", help="run the REST service (SQLite job store, local workers)")
    s.add_argument("--host", help="address to bind (default 127.0.0.1, CALDOE_HOST)")
    s.add_argument("--port", type=int, help="port (default 8000, CALDOE_PORT)")
    s.add_argument("--db", help="SQLite job store path (CALDOE_DB_PATH)")
    s.add_argument("--workers", type=int, help="local worker processes (CALDOE_WORKERS)")
    s.add_argument("--http-workers", type=int, help="uvicorn processes (CALDOE_HTTP_WORKERS)")
    s.add_argument(
        "--no-warm",
        action="store_true",
        help="do not build the studies' default design NLPs at start-up (CALDOE_WARM=false)",
    )
    b = sub.add_parser("batch", help="run a batch file of analyze/optimize requests")
    b.add_argument("file", help="batch JSON file ({'requests': [...]}), or - for stdin")
    b.add_argument("--out", help="write result JSON lines here (default standard output)")
    b.add_argument("--server", help="send the batch to a caldoe server at this URL")
    b.add_argument("--api-key", help="API key for --server")
    b.add_argument("--dask", help="run on the Dask scheduler at this address")
    b.add_argument("--workers", type=int, help="local worker processes (default: the CPUs)")
    b.add_argument("--time-limit", type=float, default=600.0, help="seconds per item")
    b.add_argument("--no-progress", action="store_true", help="no progress bar")
    b.add_argument(
        "--resume",
        metavar="OUT",
        help="finish an interrupted batch: keep the lines already in OUT, run only the "
        "items missing there, and append their lines to OUT",
    )
    pl = sub.add_parser(
        "plot",
        help="draw a request's or a saved answer's figure (plan, budget, ellipses, sweep, "
        "path, reliability)",
    )
    pl.add_argument("file", help="request or answer JSON file, or - for standard input")
    pl.add_argument(
        "--kind",
        choices=("plan", "budget", "ellipses", "sweep", "path", "reliability"),
        default="plan",
        help="reliability: a network's r and MDB per reading (default: plan)",
    )
    pl.add_argument("--out", required=True, help="the figure's file: .svg or .png")
    pl.add_argument(
        "--action",
        choices=("analyze", "optimize", "sweep"),
        help="what a request runs (default: sweep for --kind sweep, else analyze)",
    )
    fg = sub.add_parser(
        "figures", help="draw the thesis's chapter-5 figures (both measures) into a folder"
    )
    fg.add_argument("--out", required=True, help="folder for the SVG files and their requests")
    cal = sub.add_parser(
        "calibrate",
        help="calibrate a robot from its measured poses: parameters, validation, URDF, report",
        description="Identify a robot's parameters from a CSV of measured poses, validate them "
        "(hold-out CSV or k-fold), and write the answer, the DH table (CSV, JSON with the "
        "covariance), a URDF and an HTML report into --out.",
    )
    cal.add_argument("file", help="robot_calibration request JSON (e.g. examples/wam/robot.json)")
    cal.add_argument("--poses", required=True, metavar="CSV", help="the measured poses")
    cal.add_argument("--holdout", metavar="CSV", help="poses for validation only")
    cal.add_argument("--out", metavar="DIR", help="folder for the answer, tables, URDF, report")
    cal.add_argument("--format", choices=("json", "table"), default="table")
    sc = sub.add_parser("schema", help="print the JSON Schema of a request or a batch file")
    sc.add_argument("what", choices=("request", "batch"))
    return p


def _refuse(exc: RequestError) -> int:
    for e in exc.errors:
        loc = ".".join(str(x) for x in e["loc"]) or "request"
        print(f"caldoe: {loc}: {e['msg']}", file=sys.stderr)
    return EXIT_BAD_INPUT


def progress_line(done: int, planned: int, best: float | None, elapsed_s: float) -> str:
    """One line of a multistart's progress, as ``caldoe optimize`` prints it."""
    if done == 0:
        return f"caldoe: solver ready, {planned} starts planned, {elapsed_s:.1f} s"
    value = "none converged yet" if best is None else f"best objective {best:.6g}"
    return f"caldoe: start {done} of {planned}, {value}, {elapsed_s:.1f} s"


def _single(args: argparse.Namespace) -> int:
    from caldoe.schemas.responses import AnalyzeResponse, OptimizeResponse
    from caldoe.schemas.sweep import SweepResponse
    from caldoe.service import actions
    from caldoe.service.report import tables

    on_start = None
    if args.command == "optimize" and sys.stderr.isatty():

        def on_start(done: int, planned: int, best: float | None, elapsed: float) -> None:
            print(progress_line(done, planned, best, elapsed), file=sys.stderr, flush=True)

    # compiled C for the small NLPs: the first run starts the build in the background (it
    # outlives this process) and answers interpreted; later runs use the library
    data = _read(args.file)
    if isinstance(data, dict) and "requests" in data and "study" not in data:
        raise _file_error(
            f"{args.file} is a batch file (its requests are under 'requests'): run "
            f"caldoe batch {args.file}",
            "wrong_command",
        )
    if getattr(args, "csv", None):
        if not isinstance(data, dict):
            raise _file_error(f"{args.file} is not a request object", "wrong_file")
        data = {**data, "observations_csv": _read_text(args.csv)}
    response = actions.run(data, args.command, on_start=on_start, compiled=True)
    if args.format == "json":
        print(response.model_dump_json(indent=2))
    elif isinstance(response, OptimizeResponse):
        print(tables.optimize_table(response))
    elif isinstance(response, AnalyzeResponse):
        print(tables.analysis_table(response))
    elif isinstance(response, SweepResponse):
        print(tables.sweep_table(response))
    else:
        print(tables.STUDY_TABLES[response.study](response))
    if getattr(response, "status", None) == "not_converged":
        print(
            f"caldoe: the {response.study} adjustment did not converge: {response.message}",
            file=sys.stderr,
        )
        return EXIT_NOT_CONVERGED
    return EXIT_OK


def _calibrate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from caldoe.service import actions
    from caldoe.service.report import calibration_report, tables

    data = _read(args.file)
    if not isinstance(data, dict):
        raise _file_error(f"{args.file} is not a request object", "wrong_file")
    data = {**data, "study": "robot_calibration", "poses_csv": _read_text(args.poses)}
    if args.holdout:
        data["holdout_csv"] = _read_text(args.holdout)
    response = actions.run(data, "analyze")
    answer = response.model_dump(mode="json")
    if args.out:
        out = Path(args.out)
        try:
            out.mkdir(parents=True, exist_ok=True)
            files = {
                "answer.json": json.dumps(answer, indent=2) + "\n",
                "parameters.csv": answer["dh_csv"],
                "parameters.json": json.dumps(
                    {
                        "robot": answer["robot"],
                        "dh_table": answer["dh_table"],
                        "parameters": answer["parameters"],
                        "covariance": answer["covariance"],
                    },
                    indent=2,
                )
                + "\n",
                "robot.urdf": answer["urdf"],
                "report.html": calibration_report.report_html(answer),
            }
            for name, text in files.items():
                (out / name).write_text(text)
        except OSError as exc:
            print(f"caldoe: --out: cannot write into {out}: {exc.strerror}", file=sys.stderr)
            return EXIT_BAD_INPUT
        print(f"caldoe: wrote {', '.join(files)} into {out}", file=sys.stderr)
    if args.format == "json":
        print(response.model_dump_json(indent=2))
    else:
        print(tables.robot_calibration_table(response))
    return EXIT_OK if answer["status"] == "converged" else EXIT_NOT_CONVERGED


def _plot(args: argparse.Namespace) -> int:
    from caldoe.service.report import figures

    fmt = args.out.rsplit(".", 1)[-1].lower() if "." in args.out else ""
    if fmt not in ("svg", "png"):
        print("caldoe: --out: name an .svg or a .png file", file=sys.stderr)
        return EXIT_BAD_INPUT
    answer = figures.answer_for(_read(args.file), args.kind, args.action)
    data = figures.draw(answer, args.kind, fmt)
    try:
        with open(args.out, "wb") as fh:
            fh.write(data)
    except OSError as exc:
        print(f"caldoe: cannot write {args.out}: {exc.strerror}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"caldoe: wrote {args.out} ({args.kind}, {len(data)} bytes)", file=sys.stderr)
    return EXIT_OK


def _figures(args: argparse.Namespace) -> int:
    from pathlib import Path

    from caldoe.service.report import thesis_figures

    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"caldoe: --out: cannot make {out}: {exc.strerror}", file=sys.stderr)
        return EXIT_BAD_INPUT
    for fig in thesis_figures.FIGURES:
        (out / f"{fig.name}.json").write_text(json.dumps(fig.request, indent=2) + "\n")
        (out / f"{fig.name}.svg").write_bytes(thesis_figures.draw(fig))
        print(f"{fig.name}.svg  {fig.title}", flush=True)
    return EXIT_OK


def _serve(args: argparse.Namespace) -> int:
    from caldoe.service import logs
    from caldoe.service.config import Settings
    from caldoe.service.http import serving
    from caldoe.service.jobs.orphan import PARENT_ENV

    given = {
        "host": args.host,
        "port": args.port,
        "db_path": args.db,
        "workers": args.workers,
        "http_workers": args.http_workers,
        "warm": False if args.no_warm else None,
    }
    settings = Settings(**{k: v for k, v in given.items() if v is not None})
    if settings.dask_scheduler:
        require_dask()
    logs.configure()
    if not settings.auth_enabled and not _is_loopback(settings.host):
        print(
            f"caldoe: no API keys configured (CALDOE_API_KEYS): binding to 127.0.0.1 "
            f"instead of {settings.host}",
            file=sys.stderr,
        )
        settings = settings.model_copy(update={"host": "127.0.0.1"})
    elif not settings.auth_enabled:
        print("caldoe: no API keys configured: serving on localhost only", file=sys.stderr)
    dask = f", Dask {settings.dask_scheduler}" if settings.dask_scheduler else ""
    print(
        f"caldoe: starting http://{settings.host}:{settings.port}  (docs at /docs, job store "
        f"{settings.db_path}, {settings.http_workers} HTTP and {settings.workers} local "
        f"worker processes{dask}); a 'ready' line follows once it serves",
        file=sys.stderr,
    )
    # every process this one starts (HTTP workers, local workers, the warm-up, NLP builds)
    # ends once this one is gone, however it ended
    os.environ[PARENT_ENV] = str(os.getpid())
    _own_builds()
    from caldoe.service.jobs.store import JobStore, StoreError

    try:  # what every HTTP process would fail on, said once, before any starts
        JobStore(settings.db_path)
    except StoreError as exc:
        print(f"caldoe: cannot serve: {exc}", file=sys.stderr)
        return serving.START_FAILED
    if settings.http_workers == 1:
        from caldoe.service.http.app import create_app

        app: Any = create_app(settings)
    else:  # several processes: each builds its own app from the environment
        os.environ.update(
            {
                "CALDOE_DB_PATH": str(settings.db_path),
                "CALDOE_WORKERS": str(settings.workers),
                "CALDOE_HOST": settings.host,
                "CALDOE_PORT": str(settings.port),
                "CALDOE_WARM": "true" if settings.warm else "false",
            }
        )
        app = "caldoe.service.http.app:app_from_env"
    return serving.run(
        app,
        host=settings.host,
        port=settings.port,
        http_workers=settings.http_workers,
        stop_grace_s=settings.stop_grace_s,
    )


def _own_builds() -> None:
    """The NLP builds that this process's workers start end when this process does
    (``caldoe serve``, ``caldoe batch``); a plain ``caldoe optimize`` leaves its build to
    finish for the next run."""
    from caldoe.optim.design.compiled import OWNER_ENV

    os.environ[OWNER_ENV] = str(os.getpid())


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _batch(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from caldoe.schemas.jobs import JobCreate
    from caldoe.service.http.refusal import from_pydantic

    data = _read(args.file)
    if isinstance(data, dict) and "study" in data and "requests" not in data:
        raise _file_error(
            f"{args.file} is a single request, not a batch file ({{'requests': [...]}}): "
            f"run caldoe analyze {args.file} (or caldoe optimize {args.file})",
            "wrong_command",
        )
    if args.dask:
        require_dask()
    try:
        job = JobCreate.model_validate(data)
    except ValidationError as exc:
        raise RequestError(from_pydantic(exc.errors())) from exc
    if args.resume and (args.out or args.server):
        raise RequestError(
            [
                {
                    "loc": ["--resume"],
                    "msg": "--resume is its own --out, and runs locally",
                    "type": "usage",
                }
            ]
        )
    done = _finished_indices(args.resume) if args.resume else set()
    out = _open_out(args.resume or args.out, append=bool(args.resume))
    failed, unfinished = 0, False
    try:
        if args.server:
            from caldoe.client import Client

            with Client(args.server, api_key=args.api_key) as client:
                remote = client.submit(job.requests)
                final = remote.wait(progress=not args.no_progress)
                for line in remote.results():
                    out.write(line.model_dump_json() + "\n")
                failed = final.progress.failed
        else:
            failed, unfinished = _batch_locally(args, job, out, done)
    finally:
        if out is not sys.stdout:
            out.close()
    if unfinished:
        return EXIT_UNFINISHED
    return EXIT_ITEMS_FAILED if failed else EXIT_OK


def _open_out(path: str | None, *, append: bool) -> Any:
    if not path:
        return sys.stdout
    try:
        return open(path, "a" if append else "w", encoding="utf-8")  # noqa: SIM115
    except OSError as exc:
        raise RequestError(
            [{"loc": ["--out"], "msg": f"cannot write {path}: {exc.strerror}", "type": "os_error"}]
        ) from exc


def _finished_indices(path: str) -> set[int]:
    """Indices of the whole result lines in ``path``; a line cut short by an interruption is
    dropped from the file, so it holds only true lines before more are appended."""
    try:
        with open(path, encoding="utf-8") as fh:
            lines = fh.read().splitlines()
    except FileNotFoundError:
        return set()
    except (OSError, UnicodeDecodeError) as exc:
        raise RequestError(
            [{"loc": ["--resume"], "msg": f"cannot read {path}: {exc}", "type": "os_error"}]
        ) from exc
    kept, done = [], set()
    for line in lines:
        try:
            index = json.loads(line)["index"]
        except (ValueError, KeyError, TypeError):
            continue
        kept.append(line)
        done.add(int(index))
    with open(path, "w", encoding="utf-8") as fh:
        fh.writelines(x + "\n" for x in kept)
    return done


def _batch_locally(
    args: argparse.Namespace, job: Any, out: Any, done: set[int]
) -> tuple[int, bool]:
    """Run the batch here: the number of failed items, and whether some items were left
    without a line (named on standard error, with how to finish them).  On Ctrl-C, write
    no line for the items cut short, say how to finish, and exit 130."""
    import threading

    from caldoe.client.progress import ProgressBar
    from caldoe.service.config import Settings
    from caldoe.service.jobs.batch import PATIENCE_S, items_of, run_local
    from caldoe.service.jobs.executors import make_executor

    _own_builds()
    items = items_of(job)
    workers = args.workers or Settings().workers
    executor = make_executor(
        workers=workers, time_limit_s=args.time_limit, dask=args.dask, compiled=True
    )
    todo = len(items) - len(done & set(range(len(items))))
    bar = None if args.no_progress else ProgressBar(todo)
    counts = {"done": 0, "failed": 0}
    stop = threading.Event()

    def on_line(line: str, ok: bool) -> None:
        out.write(line + "\n")
        out.flush()
        counts["done" if ok else "failed"] += 1
        if bar:
            bar.update(
                counts["done"], counts["failed"], final=counts["done"] + counts["failed"] == todo
            )

    where = args.resume or args.out
    hint = (
        f"; finish it with: caldoe batch {args.file} --resume {where}"
        if where
        else "; write to a file with --out to be able to resume"
    )
    try:
        if hasattr(executor, "warm"):  # start the workers from this (the main) thread
            executor.warm()
        left = run_local(items, executor, on_line, skip=done, stop=stop)
    except KeyboardInterrupt:
        stop.set()
        written = len(done) + counts["done"] + counts["failed"]
        print(
            f"\ncaldoe: interrupted: {written} of {len(items)} items have a line{hint}",
            file=sys.stderr,
        )
        raise SystemExit(130) from None
    finally:
        executor.close()
    if left.missing:
        shown = ", ".join(map(str, left.missing[:20])) + (", ..." if len(left.missing) > 20 else "")
        print(
            f"caldoe: {len(left.missing)} of {len(items)} items have no line (items {shown}): "
            f"the executor had no worker for {PATIENCE_S:.0f} s ({left.last_loss or 'no slots'})"
            f"{hint}",
            file=sys.stderr,
        )
        return counts["failed"], True
    return counts["failed"], False


def _schema(args: argparse.Namespace) -> int:
    from pydantic import TypeAdapter

    from caldoe.schemas import JobCreate, StudyRequest

    schema = (
        JobCreate.model_json_schema()
        if args.what == "batch"
        else TypeAdapter(StudyRequest).json_schema()
    )
    print(json.dumps(schema, indent=2))
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    handlers = {
        "analyze": _single,
        "optimize": _single,
        "sweep": _single,
        "plot": _plot,
        "figures": _figures,
        "serve": _serve,
        "batch": _batch,
        "schema": _schema,
        "calibrate": _calibrate,
    }
    try:
        code = handlers[args.command](args)
        sys.stdout.flush()  # here, where a closed pipe is caught, not at the exit
        return code
    except RequestError as exc:
        return _refuse(exc)
    except ExtraMissing as exc:
        print(f"caldoe: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:
        # the reader went away (``caldoe schema request | head``): no traceback; point
        # standard output at /dev/null so the interpreter's final flush cannot fail again
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE


if __name__ == "__main__":
    sys.exit(main())
