"""``tsotan lorr-check PROBLEM.json OUTPUT.json``: replay a Start-Kit output file independently of any planner."""

from __future__ import annotations

import json
import zipfile

from ..cli import UserError
from ..lorr.check import check_output
from ..lorr.problem import LorrError, load_problem, makespan_problem


def add_arguments(parser) -> None:
    parser.add_argument("problem", help="LoRR problem JSON (its map, agents and tasks files beside it)")
    parser.add_argument("output", help="Start-Kit output JSON, or a .zip holding one (read in place, not extracted)")
    parser.add_argument("--tasks", type=int, default=None, metavar="N",
                        help="the output is a makespan-mode run (tsotan lorr --tasks N): only the first N tasks")
    parser.add_argument("--reveal", action="store_true", help="with --tasks: that run revealed them LoRR's way")
    parser.add_argument("--json", action="store_true", help="print the report as one JSON object")


def read_output(path: str) -> dict:
    try:
        if zipfile.is_zipfile(path):
            with zipfile.ZipFile(path) as archive:
                names = [n for n in archive.namelist() if n.endswith(".json")]
                if not names:
                    raise UserError(f"{path}: no .json file in the archive")
                return json.loads(archive.read(names[0]))
        with open(path, encoding="utf-8") as handle:
            return json.load(handle)
    except OSError as error:
        raise UserError(f"cannot read {path}: {error.strerror}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise UserError(f"{path} is not valid JSON: {error}") from None
    except zipfile.BadZipFile as error:
        raise UserError(f"{path}: {error}") from None


def run(args) -> int:
    try:
        problem = load_problem(args.problem)
        if args.reveal and args.tasks is None:
            raise UserError("--reveal needs --tasks N (the makespan mode)")
        if args.tasks is not None:
            problem = makespan_problem(problem, args.tasks, args.reveal)
        report = check_output(problem, read_output(args.output))
    except LorrError as error:
        raise UserError(str(error)) from None
    if args.json:
        print(json.dumps({"ok": report.ok, "errors": report.error_count, "listed": report.errors,
                          "steps": report.steps, "recount": report.recount, "claimed": report.claimed,
                          "timeouts": report.timeouts, "notes": report.notes}))
    else:
        recount = "not recountable" if report.recount is None else str(report.recount)
        print(f"{args.output}: {report.steps} steps, {report.error_count} errors, tasks finished claimed "
              f"{report.claimed}, recounted {recount}, timed-out steps {report.timeouts}")
        for line in report.errors:
            print(f"  {line}")
        if report.error_count > len(report.errors):
            print(f"  ... and {report.error_count - len(report.errors)} more")
        for note in report.notes:
            print(f"  note: {note}")
    return 0 if report.ok else 1
