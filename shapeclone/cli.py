"""The ``shapeclone`` command line (argparse)."""

from __future__ import annotations

import argparse
import json
import logging
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .errors import InputError

EPILOG_MAIN = """\
examples:
  shapeclone run                      # the registered default run (shapeclone plugins --kind runs)
  shapeclone run my.yaml --set clone.count=1000 --set clone.workers=2
  shapeclone extract my.yaml          # parents -> store, DNA table, correlations, summary
  shapeclone run my.yaml --first-clone 1000 --set output=r1   # clones 1000.. of the same chain
  shapeclone merge r0 r1 -o all       # ranges of one chain -> one run folder
  shapeclone compare runA/clones.h5 runB/clones.h5 -o cmp/
  shapeclone plugins                  # every registered implementation and its parameters
"""


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", nargs="?", help="YAML run configuration (default: the registered default run)")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value, e.g. --set clone.count=100 --set embryo.azimuthal_zones=32",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    _add_debug(p)


def _add_debug(p: argparse.ArgumentParser) -> None:
    """``--debug`` after the command too (``shapeclone run --debug``); unset, the main parser's value stands."""
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show the traceback of an error")


# (name, one-line help, description, examples) of the subcommands that read a run config
CONFIG_COMMANDS = [
    (
        "run",
        "run the steps of a config (extract, clone, compare, simulate)",
        "Run every step listed in the config's `steps:` (default: extract, clone, compare) and print where the results are.",
        "shapeclone run my.yaml --set clone.count=500\n  shapeclone run            # the registered default run",
    ),
    (
        "extract",
        "parents -> store, DNA table (CSV), correlation matrices, summary",
        "Load the parents named in the config, measure their DNA and write parents.h5, parents_dna.csv, "
        "parents_correlation_{pearson,spearman}.csv and parents_summary.json; print the summary.",
        "shapeclone extract my.yaml --set parents.path=scan.tif --set parents.voxel_size=0.012",
    ),
    (
        "clone",
        "extract, then clone: accepted clones to clones.h5 and clones_dna.csv",
        "Extract the parents, fit the sampler/embryo/polisher/QC and write the requested number of accepted clones.",
        "shapeclone clone my.yaml --set clone.count=2000 --set clone.workers=2",
    ),
    (
        "simulate",
        "mechanical twin test (the configured Simulator) of parents and/or clones",
        "Extract (and clone when the clones are simulated), then run the configured Simulator on several packings per population "
        "and write a table of means with confidence intervals.",
        "shapeclone simulate my.yaml --set simulate.packings=8 --set simulate.workers=2",
    ),
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="shapeclone",
        description="Clone 3-D shapes: learn the morphological DNA of real parents (segmented from a CT scan, level sets, "
        "meshes), generate clones with matching joint statistics, store them as level sets and meshes, "
        "prove the match with a report and with a simulation of both populations.",
        epilog=EPILOG_MAIN,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"shapeclone {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log lines (-v: debug)")
    parser.add_argument("-q", "--quiet", action="count", default=0, help="fewer log lines (-q: warnings only, -qq: errors only)")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error instead of its one-line message")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    for name, help_, description, example in CONFIG_COMMANDS:
        p = sub.add_parser(
            name,
            help=help_,
            description=description,
            epilog=f"example:\n  {example}",
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        _add_config_args(p)
        p.add_argument(
            "--resume",
            action="store_true",
            help="continue the stopped (interrupted or killed) run in the output folder from its committed clones; "
            "the result is that of one uninterrupted run",
        )
        if name in ("run", "clone"):
            p.add_argument(
                "--first-clone",
                type=int,
                default=None,
                metavar="K",
                help="make clones K .. K+count-1, exactly those a run of K+count makes (same as --set clone.first_clone=K); "
                "join such ranges with `shapeclone merge`",
            )
    _add_merge_parser(sub)
    _add_compare_and_plugins_parsers(sub)
    return parser


def _add_compare_and_plugins_parsers(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare",
        help="compare two stores or DNA tables and write the likeness report",
        description="Compare A (reference, e.g. parents) with B (e.g. clones). Each may be a shapeclone store (.h5), "
        "a DNA table (CSV written by shapeclone) or a table a registered table reader "
        "understands (shapeclone plugins --kind tables).",
        epilog="example:\n  shapeclone compare results/parents.h5 results/clones.h5 -o results/cmp",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("a", help="reference population (store .h5 or table .csv)")
    p.add_argument("b", help="population compared with it")
    p.add_argument("-o", "--output", default="shapeclone-compare", help="output folder (default: shapeclone-compare)")
    p.add_argument("--labels", nargs=2, default=None, metavar=("A", "B"), help="names shown in the report")
    p.add_argument("--seed", type=int, default=0, help="seed of the bootstrap")
    p.add_argument("--force", action="store_true", help="replace a report already in the output folder (all its files)")
    _add_debug(p)
    p = sub.add_parser(
        "plugins",
        help="list every registered implementation by kind, with its package and parameters",
        description="List the plugins found through entry points (groups shapeclone.<kind>).",
        epilog="example:\n  shapeclone plugins\n  shapeclone plugins --kind descriptors --json",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--kind",
        default=None,
        help="only this kind (sources, descriptors, samplers, embryos, polishers, quality_controls, simulators, tables, runs)",
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")
    _add_debug(p)


def _add_merge_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "merge",
        help="join the run folders of several clone ranges of one chain into one run folder",
        description="Join run folders made with `shapeclone run --first-clone K` (ranges of one chain: the same "
        "config apart from the clone count, first clone, output and workers) into one folder holding "
        "the parents' files and every clone's store entry, DNA row and targets. Ranges of another "
        "chain, overlapping ranges and missing clones are refused.",
        epilog="example:\n  shapeclone run my.yaml --set clone.count=500 --set output=r0\n"
        "  shapeclone run my.yaml --set clone.count=500 --first-clone 500 --set output=r1\n"
        "  shapeclone merge r0 r1 -o all",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run folders of the ranges (any order)")
    p.add_argument("-o", "--output", required=True, help="the merged run folder")
    p.add_argument("--force", action="store_true", help="replace the files of an existing output folder")
    _add_debug(p)


def cmd_merge(args: argparse.Namespace) -> int:
    from .ranges import merge_runs

    out = merge_runs(args.runs, args.output, force=args.force)
    record = json.loads((out / "clone_run.json").read_text())
    print(
        f"merged {len(args.runs)} ranges: clones {record['first_clone']}..{record['first_clone'] + record['clones'] - 1} in {out}"
    )
    return 0


def _load_population_table(path: str):
    """(DNA, shapes or None, the table reader's report or None) of a store, a table a registered
    table reader understands, or a shapeclone DNA CSV."""
    from .population import DNA

    p = Path(path)
    if not p.exists() and not Path(str(p) + ".parts").exists():
        raise InputError(f"{p}: no such file")
    _note_stopped_run(p)
    if p.suffix == ".h5":
        from .io.store import read_population

        return (*read_population(p), None)
    from .io.tables import find_table_reader

    reader = find_table_reader(p)
    if reader is not None:
        dna, report = reader.read(p)
        return dna, None, report
    return DNA.from_csv(p), None, None


def _refuse_folder(path: Path) -> None:
    """A folder given where a store or table belongs: say which files inside it would do."""
    if not path.is_dir():
        return
    inside = sorted(p.name for p in path.iterdir() if p.suffix in (".h5", ".csv"))[:4]
    hint = f" (it holds {', '.join(inside)})" if inside else ""
    raise InputError(f"{path}: is a folder; pass a store (.h5) or a table (.csv) inside it{hint}")


def _note_stopped_run(path: Path) -> None:
    """Say so when ``path`` is a table of a run that stopped early (its store says so itself when read)."""
    try:
        run = json.loads((path.parent / "run.json").read_text())
    except (OSError, ValueError):
        return
    if isinstance(run, dict) and run.get("complete") is False and path.suffix != ".h5":
        logging.getLogger("shapeclone").warning(
            f"{path}: from a run that stopped early ({run.get('clones_done', '?')} clones made; run.json complete: false)"
        )


def _length_unit(path: str, dna, report) -> str:
    """The length unit of a compared input ("" when unknown): a store's attribute, a table reader's
    report, else a DNA table's sidecar NAME.json ``length_unit`` or the unit its header writes."""
    if Path(path).suffix == ".h5":
        from .io.store import read_attrs

        return str(read_attrs(path).get("length_unit", "") or "")
    if report is not None:
        return str(report.get("length_unit", "") or "")
    from .io.tables import sidecar_metadata, units_length_unit

    return str(sidecar_metadata(path).get("length_unit", "") or units_length_unit(dna.units))


def _check_length_units(args: argparse.Namespace, a, b, unit_a: str, unit_b: str) -> None:
    """Refuse to compare lengths measured in two different units."""
    lengths = [c for c in a.names if c in b.columns and "-" not in (a.units.get(c, "-"), b.units.get(c, "-"))]
    if unit_a and unit_b and unit_a != unit_b and lengths:
        cols = ", ".join(lengths[:3]) + (", ..." if len(lengths) > 3 else "")
        raise InputError(
            f"{args.a} has lengths in {unit_a} and {args.b} in {unit_b} ({cols}), which cannot be compared: convert one "
            "to the other's unit (e.g. extract the parents with parents.voxel_size and parents.length_unit), or correct "
            "a DNA table's unit with length_unit in a NAME.json beside it"
        )


def _print_table_report(path: str, report: dict | None, most: int = 20) -> None:
    """A table reader's rows read/kept, its dropped rows (line, id, reason) and its notes."""
    if not report:
        return
    dropped = report.get("dropped", [])
    print(f"{path}: {report.get('rows_read')} rows read, {report.get('rows_kept')} kept, {len(dropped)} dropped")
    for d in dropped[:most]:
        print(f"  line {d.get('line')}" + (f" (id {d['id']})" if d.get("id") else "") + f": {d.get('reason')}")
    if len(dropped) > most:
        print(f"  ... and {len(dropped) - most} more dropped rows")
    for note in report.get("notes", []):
        print(f"  note: {note}")


def cmd_compare(args: argparse.Namespace) -> int:
    from .report.html import existing_report

    for path in (args.a, args.b):  # before anything is computed or written
        if not Path(path).exists() and not Path(str(path) + ".parts").exists():
            raise InputError(f"{path}: no such file")
        _refuse_folder(Path(path))
    out = Path(args.output)
    from .resources import check_output_folder

    check_output_folder(out, "-o")
    found = existing_report(out)
    if found is not None and not args.force:
        raise InputError(f"{out} already holds a report ({found.name}); pass --force to replace it or choose another -o folder")
    from .io.lock import check_free, folder_lock

    check_free(out.parent)  # e.g. -o RUN/report while that run writes its own report
    with folder_lock(out, f"shapeclone compare {args.a} {args.b}"):
        return _compare_into(args, out)


def _compare_into(args: argparse.Namespace, out: Path) -> int:
    import numpy as np

    from .report import compare, write_report

    a, shapes_a, report_a = _load_population_table(args.a)
    b, shapes_b, report_b = _load_population_table(args.b)
    unit_a, unit_b = _length_unit(args.a, a, report_a), _length_unit(args.b, b, report_b)
    _check_length_units(args, a, b, unit_a, unit_b)
    _print_table_report(args.a, report_a)
    _print_table_report(args.b, report_b)
    labels = tuple(args.labels) if args.labels else (Path(args.a).stem, Path(args.b).stem)
    unit = unit_a or unit_b or None
    comp = compare(a, b, labels=labels, rng=np.random.default_rng(args.seed), length_unit=unit)
    index = write_report(
        comp,
        out,
        shapes_a=shapes_a[:5] if shapes_a else None,
        shapes_b=shapes_b[:5] if shapes_b else None,
        seed=args.seed,
        overwrite=args.force,
    )
    from .report.verdict import verdict_line

    print(verdict_line(comp.verdict()))
    print(f"report: {index}")
    return 0


def cmd_plugins(args: argparse.Namespace) -> int:
    from .registry import list_plugins

    rows = list_plugins()
    if args.kind:
        rows = [r for r in rows if r["kind"] == args.kind]
        if not rows:
            from .registry import _check_kind

            _check_kind(args.kind)
    if args.json:
        print(json.dumps(rows, indent=2, default=str))
        return 0
    kind = None
    for r in rows:
        if r["kind"] != kind:
            kind = r["kind"]
            print(f"\n{kind}:")
        print(f"  {r['name']:<22} {r['package']} {r['version']}  ({r['value']})")
        if "error" in r:
            print(f"      ERROR: {r['error']}")
            continue
        if r.get("summary"):
            print(textwrap.indent(textwrap.fill(r["summary"], 90), "      "))
        for prm in r.get("params", []):
            cons = f" [{', '.join(prm['constraints'])}]" if prm["constraints"] else ""
            default = "required" if prm["required"] else f"default {prm['default']!r}"
            desc = f" - {prm['description']}" if prm["description"] else ""
            print(f"      {prm['name']}: {prm['type']}{cons}, {default}{desc}")
    return 0


def cmd_run(args: argparse.Namespace, steps: Sequence[str] | None) -> int:
    from . import config, interrupts
    from .errors import Interrupted
    from .pipeline import Pipeline

    overrides = list(args.overrides)
    if getattr(args, "first_clone", None) is not None:
        overrides.append(f"clone.first_clone={args.first_clone}")
    out = None
    try:
        with interrupts.graceful():
            run = config.load(args.config, overrides)  # validates everything before anything is written
            out = Path(run.config.output)
            pipe = Pipeline.from_config(run, progress=not args.no_progress)
            ctx = pipe.run(run.config.steps if steps is None else steps, resume=args.resume)
    except (Interrupted, KeyboardInterrupt) as exc:
        return _interrupted(exc, args, out)
    print("\nresults:")
    for k, v in ctx.files.items():
        print(f"  {k:<28} {v}")
    return 0


def _interrupted(exc: BaseException, args: argparse.Namespace, out: Path | None) -> int:
    """The one line after a stop (SIGINT/SIGTERM): what is kept and the exact command that resumes; exit status 130."""
    import shlex

    if out is None:  # stopped while reading the config: nothing written
        print("\nshapeclone: interrupted before the run started; nothing was written", file=sys.stderr)
        return 130
    cmd = ["shapeclone", args.command, *([args.config] if args.config else [])]
    cmd += [a for o in args.overrides for a in ("--set", o)]
    cmd += ["--first-clone", str(args.first_clone)] if getattr(args, "first_clone", None) is not None else []
    cmd += ["--no-progress"] if args.no_progress else []
    print(
        f"\nshapeclone: interrupted ({exc or 'stopped'}); committed results kept in {out}; "
        f"resume with: {shlex.join([*cmd, '--resume'])}",
        file=sys.stderr,
    )
    return 130


def configure_logging(verbosity: int = 0) -> None:
    """One stderr handler for the ``shapeclone`` logger and each registered plugin package's: INFO
    (steps and heartbeats) at verbosity 0, DEBUG above, WARNING at -1, ERROR below; Dask's own
    loggers only for errors."""
    from .registry import plugin_packages

    level = logging.DEBUG if verbosity > 0 else {0: logging.INFO, -1: logging.WARNING}.get(verbosity, logging.ERROR)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(asctime)s %(message)s", "%H:%M:%S"))
    for name in dict.fromkeys(("shapeclone", *plugin_packages())):
        log = logging.getLogger(name)
        for old in [h for h in log.handlers if getattr(h, "_shapeclone_cli", False)]:
            log.removeHandler(old)
        handler._shapeclone_cli = True  # type: ignore[attr-defined]
        log.addHandler(handler)
        log.setLevel(level)
        log.propagate = False
    for name in ("distributed", "tornado", "bokeh"):
        logging.getLogger(name).setLevel(logging.ERROR)


def console() -> None:
    """The ``shapeclone`` command: :func:`main`, then exit with its status; after a failed HDF5
    write without the interpreter's teardown, where libhdf5 would flush the failed file again and
    crash (SIGSEGV instead of the status)."""
    status = main()
    store = sys.modules.get("shapeclone.io.store")
    if status and getattr(store, "WRITE_FAILED", False):
        import os

        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    sys.exit(status)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(args.verbose - args.quiet)
    if args.command is None:
        parser.print_help()
        return 2
    if not args.debug:  # h5py's object finalisers re-report a failed write as tracebacks (through both hooks)
        sys.unraisablehook = _quiet_unraisable
        sys.excepthook = _quiet_h5py_excepthook(sys.excepthook)
    try:
        return _dispatch(args)
    except BrokenPipeError:  # output piped into e.g. `head`, which closed early: not an error
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as exc:  # every error is one sentence and an exit status (docs/failures.md); --debug: the traceback
        if args.debug:
            raise
        from .errors import explain

        message, status = explain(exc)
        print(f"shapeclone: {message}", file=sys.stderr)
        return status


def _quiet_unraisable(unraisable: Any) -> None:
    """An exception in a finaliser (e.g. h5py closing a file after a failed write), logged at debug level only."""
    logging.getLogger("shapeclone").debug("ignored in %r: %s", unraisable.object, unraisable.exc_value)


def _quiet_h5py_excepthook(previous: Any) -> Any:
    """``sys.excepthook`` that logs an exception raised inside h5py's finalisers at debug level, others as before."""
    import traceback

    def hook(kind: type, value: BaseException, tb: Any) -> None:
        frames = traceback.extract_tb(tb)
        if frames and "h5py" in frames[-1].filename:
            logging.getLogger("shapeclone").debug("h5py finaliser: %s", value)
            return
        previous(kind, value, tb)

    hook._shapeclone_quiet = True  # type: ignore[attr-defined]
    return previous if getattr(previous, "_shapeclone_quiet", False) else hook


def _dispatch(args: argparse.Namespace) -> int:
    if args.command == "plugins":
        return cmd_plugins(args)
    if args.command == "compare":
        return cmd_compare(args)
    if args.command == "merge":
        return cmd_merge(args)
    steps = {"run": None, "extract": ["extract"], "clone": ["extract", "clone"], "simulate": ["extract", "simulate"]}[
        args.command
    ]
    if args.command == "simulate":
        from . import config as _cfg

        run = _cfg.load(args.config, args.overrides)
        if run.config.simulate and "clones" in run.config.simulate.populations:
            steps = ["extract", "clone", "simulate"]
    return cmd_run(args, steps)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
