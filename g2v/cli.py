"""`g2v`: run the pipeline, see what is stale and why, look at artifacts, clean the store.

Only `g2v run` with something to do starts Prefect (its temporary server costs 10-15 s); a run where every
stage is already in the store, and `g2v status`, are answered from the manifests alone.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from g2v.cli_args import plan_args
from g2v.errors import InputError, ParamError


def _run_points_on_prefect(name: str, points: list, workers: int, run_point) -> None:
    """`g2v experiment --workers N`: the points through the Prefect flow of flows/experiment.py. Passed in from
    here so that g2v/experiments/ (Prefect-free) never imports flows/."""
    from flows.experiment import run_parallel
    run_parallel(name, points, workers, run_point)


def _open(args):
    from g2v.engine.session import open_plan
    return open_plan(args.params, args.overrides, args.store, getattr(args, "until", None))


def cmd_run(args) -> int:
    from g2v.engine.plan import stale_reasons
    from g2v.engine.runner import format_result, run_stages

    if args.flow != "full-pipeline":
        raise ParamError(f"unknown flow '{args.flow}': the only flow is 'full-pipeline'")
    plan = _open(args)
    for f in args.force:
        if f not in plan.stages:
            raise ParamError(f"--force {f}: not a stage of this run ({', '.join(plan.order)})")
    stale = [n for n in plan.order if n in args.force or stale_reasons(plan, n)]
    t0 = time.perf_counter()
    if not stale:
        # Nothing to compute: answer from the manifests without paying for Prefect's start-up.
        run_stages(plan, report=lambda r: print(format_result(r)))
        print(f"all {len(plan.order)} stages cached ({time.perf_counter() - t0:.2f}s); Prefect not started")
        return 0
    from g2v.engine.prefect_env import configure
    plan.store.ensure()  # Prefect's home goes inside: the store (and its marker) must exist first
    configure(plan.store.prefect_home)  # for a remote store: in its local mirror
    from flows.full_pipeline import full_pipeline
    # Claimed from now, not only once the flow starts: Prefect's start-up takes seconds, in which a gc could
    # remove what this run is about to reuse.
    with plan.store.claim(plan.artifacts):
        full_pipeline(params_file=args.params, overrides=args.overrides, store=plan.store.location,
                      until=args.until, force=args.force)
    print(f"done in {time.perf_counter() - t0:.2f}s")
    return 0


def cmd_status(args) -> int:
    from g2v.engine.plan import status
    rows = status(_open(args))
    if args.json:
        print(json.dumps({"stages": rows}))
        return 0
    for r in rows:
        state = "up to date" if r["up_to_date"] else "stale"
        print(f"{r['stage']:<16} {state:<11} {r['key'][:8]}")
        for reason in r["reasons"]:
            print(f"    {reason}")
    return 0


def cmd_dag(args) -> int:
    """The DAG and the catalog from g2v/pipeline.py alone: no params, no store, nothing imported but it."""
    from g2v import pipeline
    if args.markdown:
        print(pipeline.writes_table())
        return 0
    for s in pipeline.STAGES:
        reads = ", ".join(s.inputs) if s.inputs else "(the corpus)"
        print(f"{s.name:<16} <- {reads}    params: {', '.join(s.params)}    {s.module}")
        print(f"{'':<16}    {s.doc}")
        for o in s.outputs:
            columns = f"  [{', '.join(o.columns)}]" if o.columns else ""
            print(f"{'':<16}    {o.name:<22} {o.path}{'  (optional)' if o.optional else ''}{columns}")
    return 0


def _size(n: float) -> str:
    for unit in ("B", "KB", "MB", "GB"):
        if n < 1024 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} GB"


def cmd_artifacts(args) -> int:
    plan = _open(args)
    current = {name: sp.key for name, sp in plan.stages.items()}
    any_ = False
    for stage, art in plan.store.stored():
        m = plan.store.manifest(stage, art.name) or {}
        size = sum(f.get("size", 0) for f in m.get("files", []))
        mark = "current" if current.get(stage, "")[:len(art.name)] == art.name else ""
        when = m.get("finished", "incomplete")
        print(f"{stage:<16} {art.name}  {when:<25} {_size(size):>10}  {mark}")
        any_ = True
    if not any_:
        print(f"no artifacts in {plan.store.location}")
    return 0


def cmd_show(args) -> int:
    plan = _open(args)
    if args.stage not in plan.stages:
        raise ParamError(f"unknown stage '{args.stage}' (stages: {', '.join(plan.order)})")
    sp = plan.stages[args.stage]
    art = plan.store.path(args.stage, sp.key)
    verdict = plan.store.check(args.stage, sp.key)
    if verdict.state == "missing":
        pointed = plan.store.latest_pointer(args.stage)
        if pointed is None or plan.store.manifest(args.stage, pointed) is None:
            print(f"{args.stage}: no artifact yet; run `g2v run full-pipeline --until {args.stage}`")
            return 1
        art = plan.store.path(args.stage, pointed)
        verdict = plan.store.check_dir(art)
        print(f"(the current params' artifact is missing; showing the last run's)")
    if not verdict.ok:
        # Reading a damaged Parquet file ends in a Thrift error that says nothing about why.
        print(f"{args.stage} {art.name}: {verdict.reason}; `g2v run full-pipeline` sets it aside and recomputes it")
        return 1
    m = plan.store.manifest(args.stage, art.name) or {}
    art = plan.store.local_dir(args.stage, art.name)
    print(f"{args.stage}  {m.get('key', '')[:16]}  {art}")
    if m.get("metrics"):
        print("metrics: " + ", ".join(f"{k}={v}" for k, v in m["metrics"].items()))
    for param, c in (m.get("chosen") or {}).items():
        print(f"chosen: {param} = {c['value']}  ({c['rule']})")
    import pyarrow.parquet as pq
    for f in m.get("files", []):
        print(f"- {f['path']}  {_size(f['size'])}" + (f"  {f['rows']} rows" if "rows" in f else ""))
        if f["path"].endswith(".parquet"):
            pf = pq.ParquetFile(art / f["path"])
            print("  schema: " + ", ".join(f"{fld.name}: {fld.type}" for fld in pf.schema_arrow))
            import pandas as pd
            with pd.option_context("display.width", 160, "display.max_columns", 12,
                                   "display.max_colwidth", 40):
                head = pf.read_row_group(0).slice(0, args.rows).to_pandas() if pf.num_row_groups else None
                if head is not None:
                    print("  " + head.to_string(max_rows=args.rows).replace("\n", "\n  "))
    return 0


def cmd_gc(args) -> int:
    from g2v.engine.gc import collect
    plan = _open(args)
    found = collect(plan, remove=args.yes)
    for stage, art, size in found.removed:
        print(f"{'removed' if args.yes else 'would remove'} {stage}/{art.name}  {_size(size)}")
    if found.kept_claimed:
        print(f"kept {found.kept_claimed} artifacts that a running `g2v run` or experiment has claimed")
    if found.damaged:
        size = plan.store.damaged_bytes()
        print(f"{len(found.damaged)} damaged artifacts set aside in {plan.store.damaged_dir} "
              f"({_size(size)}): never removed by gc; delete them by hand once looked at")
    if not found.removed:
        print("nothing to remove")
    elif not args.yes:
        total = sum(size for _, _, size in found.removed)
        print(f"{len(found.removed)} artifacts, {_size(total)}; run `g2v gc --yes` to delete them")
    return 0


def cmd_verify(args) -> int:
    from g2v.engine.session import default_store, runtime_params
    from g2v.engine.location import open_store
    from g2v.engine.verify import verify_store
    if args.stage is not None:
        from g2v.pipeline import stage
        stage(args.stage)  # an unknown name is an error that names the nearest
    store = open_store(args.store or default_store(), runtime_params(args.params))
    t0 = time.perf_counter()
    checked = verify_store(store, args.stage)
    bad = [c for c in checked if not c.verdict.ok]
    for c in bad:
        print(f"{c.stage}/{c.path.name}  {c.verdict.reason}")
    unhashed = sum(c.verdict.unhashed for c in checked)
    files = sum(c.verdict.files for c in checked)
    size = sum(c.verdict.bytes for c in checked)
    print(f"checked {len(checked)} artifacts ({files} files, {_size(size)}) in {time.perf_counter() - t0:.2f}s: "
          + (f"{len(bad)} damaged" if bad else "all intact")
          + (f"; {unhashed} files from an older g2v have no hash (size checked only)" if unhashed else ""))
    if bad:
        print("`g2v run full-pipeline` recomputes the damaged artifacts it needs and moves each to "
              f"{store.damaged_dir}")
    return 1 if bad else 0


def cmd_push_pull(args) -> int:
    from g2v.engine.location import open_store
    from g2v.engine.session import default_store, runtime_params
    from g2v.engine.sync import transfer
    runtime = runtime_params(args.params)
    local = open_store(args.store or default_store(), runtime)
    other = open_store(args.remote, runtime)
    src, dst = (local, other) if args.command == "push" else (other, local)
    t0 = time.perf_counter()
    done = transfer(src, dst)
    for stage, key16, size in done.moved:
        print(f"{args.command}ed {stage}/{key16}  {_size(size)}")
    for stage, key16, why in done.skipped:
        print(f"skipped {stage}/{key16}: {why}")
    total = sum(size for _, _, size in done.moved)
    print(f"{len(done.moved)} artifacts moved ({_size(total)}), {done.present} already in {dst.location} "
          f"({time.perf_counter() - t0:.2f}s)")
    return 1 if done.skipped else 0


def _utterance(args, plan) -> tuple[list[str], list[float], list[float], float]:
    """The words to say, their times and the utterance's duration, checked against the duration bound
    before any model is loaded (a word timed at 10000000 s would otherwise be generated frame by frame)."""
    limit = plan.params["runtime"]["max_generate_seconds"]
    bound = (f"g2v generate accepts at most {limit:g} s (runtime.max_generate_seconds; raise it with "
             f"--set runtime.max_generate_seconds=SECONDS)")
    if args.text is not None:
        from g2v.generation import timed_words
        rate = plan.params["generate"]["speaking_rate"]
        words, starts, ends, duration = timed_words(args.text, rate)
        if duration > limit:
            raise ParamError(f"--text: {len(words)} words at generate.speaking_rate {rate:g} words/s last "
                             f"{duration:.1f} s; {bound}")
    else:
        from g2v.generation import transcript_duration
        from g2v.text.transcripts import read_transcript, words_table
        table = words_table("input", read_transcript(args.transcript, args.format))
        words, starts, ends = table["norm"].tolist(), table["start"].tolist(), table["end"].tolist()
        duration = transcript_duration(ends)
        if duration > limit:
            last = table.loc[table["end"].idxmax()]
            raise InputError(args.transcript, f"the words run to {last['end']:g} s (the last to end is "
                                              f"{last['word']!r}); {bound}")
    if not words:
        raise ParamError("the input has no words")
    return words, starts, ends, duration


def cmd_generate(args) -> int:
    if (args.text is None) == (args.transcript is None):
        raise ParamError("give exactly one of --text or --transcript")
    plan = _open(args)
    words, starts, ends, duration = _utterance(args, plan)

    from g2v.engine.lineage import resolve_models
    from g2v.generation import Generator, utterance_to_bvh
    from g2v.systems import load_corpus_context
    import torch
    # One utterance is a chain of tiny GRU steps: a second thread only adds hand-offs (bench/generate.py
    # measured a median of 51 ms on one thread against 138 ms on two, on a loaded 2-core machine).
    torch.set_num_threads(1)
    g = plan.params["generate"]
    try:
        dirs = resolve_models(plan.store, args.key)
    except FileNotFoundError as e:
        print(f"g2v: {e}", file=sys.stderr)
        return 1
    corpus = load_corpus_context(dirs["ingest"], dirs["preprocess"])
    gen = Generator.load(dirs["preprocess"], dirs["dae"], dirs["vqvae"], dirs["chunk"], dirs["translator"],
                         corpus.fps, retrieval=g["decoder"] == "retrieval")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    info = utterance_to_bvh(gen, corpus, words, starts, ends, duration, out, g)
    print(f"wrote {out}: {info['seconds']:.2f} s of motion ({info['frames']} frames at {corpus.fps:g} fps), "
          f"{len(words)} words, {len(info['tokens'])} gesture tokens")
    return 0


def cmd_serve(args) -> int:
    from g2v.serve.server import ServeOptions, serve

    if not 0 < args.port < 65536:
        raise ParamError(f"--port {args.port}: expected a port number 1-65535")
    if args.workers < 1:
        raise ParamError(f"--workers {args.workers}: expected at least 1")
    return serve(ServeOptions(store=args.store, host=args.host, port=args.port, params_file=args.params,
                              overrides=args.overrides, key=args.key, workers=args.workers,
                              max_seconds=args.max_seconds))


def cmd_report(args) -> int:
    from g2v.report.tables import print_report
    plan = _open(args)
    art = plan.store.latest_dir("evaluate")
    if art is None:
        print("g2v: no evaluation yet: run `g2v run full-pipeline`", file=sys.stderr)
        return 1
    print(print_report(art))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="g2v", description="Gesture2Vec text-to-gesture pipeline")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="run the full-pipeline flow (cached stages are reused)")
    p.add_argument("flow", help="full-pipeline")
    plan_args(p)
    p.add_argument("--force", action="append", default=[], metavar="STAGE",
                   help="recompute STAGE even if its artifact exists (repeatable)")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("status", help="which stages are up to date, and why not")
    plan_args(p)
    p.add_argument("--json", action="store_true", help="one JSON object")
    p.set_defaults(func=cmd_status)

    p = sub.add_parser("dag", help="the stages, what each reads, and the files each writes (the catalog)")
    p.add_argument("--markdown", action="store_true", help="the README's \"what each stage writes\" table")
    p.set_defaults(func=cmd_dag)

    p = sub.add_parser("artifacts", help="what is stored, per stage")
    plan_args(p)
    p.set_defaults(func=cmd_artifacts)

    p = sub.add_parser("show", help="a stage's artifact: path, tables, schemas, first rows")
    p.add_argument("stage")
    plan_args(p)
    p.add_argument("--rows", type=int, default=5)
    p.set_defaults(func=cmd_show)

    p = sub.add_parser("gc", help="remove artifacts the current params no longer reach")
    # No --until: gc keeps what the full DAG of the current params needs, or it would empty the store.
    plan_args(p, until=False)
    p.add_argument("--yes", action="store_true", help="really delete")
    p.set_defaults(func=cmd_gc)

    p = sub.add_parser("verify", help="re-read every artifact's files and compare them with their hashes")
    p.add_argument("--stage", help="only this stage's artifacts")
    p.add_argument("--params", metavar="FILE", help="params file, for runtime.storage_options (default: ./params.yaml)")
    p.add_argument("--store", default=None, help="artifact store (default: ./artifacts or $G2V_STORE)")
    p.set_defaults(func=cmd_verify)

    for name, direction in (("push", "from the local store to REMOTE"), ("pull", "from REMOTE into the local store")):
        p = sub.add_parser(name, help=f"copy artifacts {direction}, only those the other side lacks")
        p.add_argument("remote", help="the other store: s3://bucket/prefix, another fsspec URL, or a path")
        p.add_argument("--store", default=None, help="the local store (default: ./artifacts or $G2V_STORE)")
        p.add_argument("--params", metavar="FILE", help="params file, for runtime.storage_options")
        p.set_defaults(func=cmd_push_pull)

    p = sub.add_parser("generate", help="text (or a transcript) -> a BVH, with the last run's models")
    p.add_argument("--text", help="what the agent says")
    p.add_argument("--transcript", metavar="FILE", help="a timed transcript (Google JSON, TSV, TextGrid, Gentle)")
    p.add_argument("--format", default="auto", choices=("auto", "google", "tsv", "textgrid", "gentle"),
                   help="transcript format (default: auto)")
    p.add_argument("--out", required=True, help="BVH file to write")
    p.add_argument("--key", help="a translator or generate artifact key (prefix); default: the last run's")
    plan_args(p)
    p.set_defaults(func=cmd_generate)

    from g2v.serve.server import DEFAULT_HOST, DEFAULT_MAX_SECONDS, DEFAULT_PORT
    p = sub.add_parser("serve", help="a local HTTP service: an utterance in, motion out (JSON or BVH)")
    p.add_argument("--host", default=DEFAULT_HOST,
                   help=f"address to listen on (default: {DEFAULT_HOST}, this machine only; see the README "
                        "before choosing another)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"default: {DEFAULT_PORT}")
    p.add_argument("--store", default=None, help="artifact store (default: ./artifacts or $G2V_STORE)")
    p.add_argument("--params", metavar="FILE",
                   help="serve the models these params train (default: the last run's); its generate section "
                        "gives the defaults of each request")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one param (repeatable); outside generate.* it picks the run")
    p.add_argument("--key", help="a translator or generate artifact key (prefix) instead")
    p.add_argument("--workers", type=int, default=2,
                   help="threads that turn decoded tokens into answers (default: 2); the translator decodes "
                        "the requests waiting together on a thread of its own")
    p.add_argument("--max-seconds", type=float, default=DEFAULT_MAX_SECONDS,
                   help=f"longest utterance answered (default: {DEFAULT_MAX_SECONDS:g} s)")
    p.set_defaults(func=cmd_serve)

    p = sub.add_parser("report", help="the last evaluation's table and where its report is")
    plan_args(p)
    p.set_defaults(func=cmd_report)

    from g2v.experiments.cli import register
    register(sub, parallel=_run_points_on_prefect)
    return parser


def _show_warnings() -> None:
    """Stage warnings (g2v.engine.runner.StageContext.warn) as one plain line each on stderr."""
    import logging
    log = logging.getLogger("g2v")
    if not log.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("g2v: %(message)s"))
        handler.setLevel(logging.WARNING)
        log.addHandler(handler)
        log.setLevel(logging.INFO)
        log.propagate = False


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _show_warnings()
    try:
        return args.func(args)
    except BrokenPipeError:
        # The reader went away (`g2v status | head`): not an error of ours. Point stdout at /dev/null so the
        # interpreter's final flush does not raise again.
        import os
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except (ParamError, InputError, KeyError) as e:
        msg = e.args[0] if isinstance(e, KeyError) and e.args else str(e)
        print(f"g2v: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("g2v: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # a failed stage: one line, the traceback only on request
        import os
        import traceback
        if os.environ.get("G2V_TRACEBACK"):
            traceback.print_exc()
        print(f"g2v: error: {type(e).__name__}: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
