"""`g2v experiment NAME`: the pipeline over a grid of params, or a preset (table2, table3), sharing stages.

    g2v experiment seeds --grid dae.seed=0,1 --grid vqvae.seed=0,1     # 4 points: the product
    g2v experiment table3 --set dae.epochs=5                           # the preset's 4 named points
    g2v experiment table2 --list                                       # points, and which are done
    g2v experiment seeds                                               # resume with the stored definition

The points come from --grid (NAME is then only a name), else from the preset called NAME, else from
<root>/NAME/experiment.json (running NAME again with no --grid, --set, --params or --until). Without
--workers the points run one after another in this process and Prefect is not started; --workers N runs them
N at a time through the Prefect flow "experiment" (not started either when every point is done). Exit status:
0 when every point is done, 1 when some point failed (the others still ran), 2 for a bad grid or param (one
line), 130 when interrupted (rerun the same command to resume).
"""
from __future__ import annotations

import argparse

from g2v.cli_args import plan_args
from g2v.errors import ParamError

DEFAULT_ROOT = "experiments"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from g2v.experiments.presets import PRESETS
    p.add_argument("name", help="the experiment's name (a folder under --root), or a preset: "
                                + ", ".join(PRESETS))
    p.add_argument("--grid", action="append", default=[], metavar="SECTION.KEY=V1,V2,...",
                   help="vary one param over these values (repeatable: the points are the product)")
    plan_args(p, set_help="override one param for every point (repeatable)",
              until_help="run every point only up to STAGE (and what it needs)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="run N points at a time through Prefect (default: one after another, no Prefect)")
    p.add_argument("--list", action="store_true", help="print the points and which are done; run nothing")
    p.add_argument("--root", default=DEFAULT_ROOT, help=f"where experiment folders go (default: ./{DEFAULT_ROOT})")
    p.add_argument("--force-new", action="store_true",
                   help="replace NAME's stored definition and results (the store keeps every artifact)")


def register(subparsers, parallel=None) -> argparse.ArgumentParser:
    """`parallel`: what runs the points with --workers (the CLI passes the Prefect flow's runner)."""
    p = subparsers.add_parser("experiment", help="run the pipeline over a grid of params or a preset "
                                                 "(table2, table3), sharing cached stages")
    add_arguments(p)
    p.set_defaults(func=lambda args: cmd_experiment(args, parallel))
    return p


def definition_from_args(args):
    """The experiment's definition: --grid, else the preset NAME, else NAME's stored one."""
    from g2v.engine.session import default_params_file
    from g2v.experiments.grid import parse_grid, product
    from g2v.experiments.presets import PRESETS
    from g2v.experiments.record import Definition, ExperimentDir

    folder = ExperimentDir(args.root, args.name)
    params_file = args.params
    if params_file is None:
        default = default_params_file()
        params_file = None if default is None else str(default)
    if args.grid:
        axes = [parse_grid(g) for g in args.grid]
        return folder, Definition(product(axes), list(args.overrides), params_file, args.until, None, axes)
    if args.name in PRESETS:
        preset = PRESETS[args.name]
        return folder, Definition(preset.points(), [*preset.base, *args.overrides], params_file, args.until,
                                  preset.name, list(preset.axes))
    stored = folder.definition()
    if stored is None:
        raise ParamError(f"experiment {args.name!r}: no points; give --grid section.key=v1,v2,... or use a "
                         f"preset ({', '.join(PRESETS)})")
    # Resuming by name: what the command line gives replaces the stored value (and must then match it).
    if args.overrides:
        stored.base = list(args.overrides)
    if args.params is not None:
        stored.params_file = args.params
    if args.until is not None:
        stored.until = args.until
    return folder, stored


def cmd_experiment(args, parallel=None) -> int:
    from g2v.engine.location import open_store
    from g2v.engine.session import default_store, runtime_params
    from g2v.experiments.presets import PRESETS
    from g2v.experiments.run import ExperimentRun, list_points

    if args.workers is not None and args.workers < 1:
        raise ParamError(f"--workers {args.workers}: expected a positive number of points at a time")
    folder, definition = definition_from_args(args)
    store = open_store(args.store or default_store(), runtime_params(args.params))
    if args.list:
        for line in list_points(definition, folder, store):
            print(line)
        return 0
    note = PRESETS[definition.preset].doc if definition.preset in PRESETS else ""
    experiment = ExperimentRun(definition, folder, store, out=lambda s: print(s, flush=True), title_note=note)
    experiment.plan()
    with folder.lock():
        experiment.start(force_new=args.force_new)
        mode = f"{args.workers} at a time through Prefect" if args.workers else "one after another, no Prefect"
        print(f"experiment {folder.name}: {len(experiment.points)} points, {mode}; store {store.location}",
              flush=True)
        failed = experiment.run(args.workers, parallel)
    return 1 if failed else 0
