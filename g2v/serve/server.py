"""`g2v serve`: choose a run's models, load them once, serve them with uvicorn until interrupted."""
from __future__ import annotations

import shutil
import signal
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from g2v.engine.store import Store

if TYPE_CHECKING:  # the models' modules load torch: `g2v --help` and the parser must not pay for that
    from g2v.serve.motion import MotionService

LOOPBACK = ("127.0.0.1", "::1", "localhost")
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
DEFAULT_MAX_SECONDS = 60.0
# uvicorn answers 503 past this many open connections instead of queueing without end.
MAX_CONNECTIONS = 64


@dataclass
class ServeOptions:
    store: str | None = None
    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    params_file: str | None = None
    overrides: list[str] = field(default_factory=list)
    key: str | None = None
    workers: int = 2
    max_seconds: float = DEFAULT_MAX_SECONDS


def names_a_run(params_file: str | None, overrides: list[str]) -> bool:
    """--params, or a --set outside the generate section, names a run: the one those params train. A --set of
    generate.* only changes how the last run's models are used, as it does for `g2v generate`."""
    return params_file is not None or any(o.split(".", 1)[0].strip() != "generate" for o in overrides)


class ReadOnlyStore(Store):
    """A store the service reads and never writes into. Checking an artifact's files against its manifest
    refreshes the store's stamps of files found intact (.cache/verified/); here those stamps are read from, and
    refreshed in, a private copy instead, so a file whose stamp is current is still not re-read."""

    def __init__(self, root, scratch: Path):
        super().__init__(root)
        self._scratch = Path(scratch)

    def _stamps(self, art: Path) -> Path | None:
        real = super()._stamps(art)
        if real is None:
            return None
        copy = self._scratch / art.parent.name / real.name
        if not copy.exists():
            copy.parent.mkdir(parents=True, exist_ok=True)
            if real.is_file():
                shutil.copyfile(real, copy)
        return copy


def load_service(opts: ServeOptions) -> "MotionService":
    from g2v.engine.session import default_params_file, default_store
    from g2v.params import load_params

    params = load_params(opts.params_file if opts.params_file is not None else default_params_file(),
                         opts.overrides)
    with tempfile.TemporaryDirectory(prefix="g2v-serve-stamps-") as scratch:
        return _load(opts, params, open_read_only(opts.store or default_store(), params.get("runtime"),
                                                  Path(scratch)))


def open_read_only(location, runtime: dict | None, scratch: Path):
    """The store at `location` opened for reading only: a local one as a ReadOnlyStore (stamps in `scratch`),
    a remote one (s3://...) refusing every write to the bucket. Its local mirror is this machine's cache of
    the bucket's objects, not the store: the models are downloaded into it, as every command does."""
    from g2v.engine.location import is_remote, local_root, open_store
    if is_remote(location):
        return open_store(location, runtime, read_only=True)
    return ReadOnlyStore(local_root(location), scratch)


def _load(opts: ServeOptions, params: dict, store) -> "MotionService":
    from g2v.serve.motion import MotionService

    key = opts.key
    if key is None and names_a_run(opts.params_file, opts.overrides):
        from g2v.engine.plan import build_plan
        # Only keys are computed; like every g2v command this may refresh the store's .cache of file hashes.
        key = build_plan(params, store, until="translator").stages["translator"].key
        if not store.is_complete("translator", key):
            raise FileNotFoundError(f"the translator these params train ({key[:8]}) is not in {store.location}: "
                                    "train it with `g2v run full-pipeline --until translator` and the same "
                                    "--params/--set")
    return MotionService.load(store, key, params["generate"], opts.max_seconds)


def serve(opts: ServeOptions) -> int:
    import torch
    import uvicorn

    from g2v.serve.app import create_app

    class Server(uvicorn.Server):
        async def startup(self, sockets=None):
            await super().startup(sockets)
            if self.started:  # say where only once the port is really ours
                _announce(opts, service)

    # One intra-op thread: a second only adds hand-offs between tiny GRU steps, and the other core goes to
    # the worker threads that finish answers while the translator decodes the next batch.
    torch.set_num_threads(1)
    try:
        service = load_service(opts)
    except FileNotFoundError as e:
        print(f"g2v: {e}", file=sys.stderr)
        return 1
    try:
        server = Server(uvicorn.Config(
            create_app(service, workers=opts.workers), host=opts.host, port=opts.port, log_level="warning",
            access_log=False, lifespan="on", limit_concurrency=MAX_CONNECTIONS, timeout_graceful_shutdown=5))
        # uvicorn stops on SIGINT or SIGTERM, then raises the signal again for the previous handler. Made the
        # same as Ctrl-C, a SIGTERM (systemd, docker stop) then ends through the `finally` below too, so the
        # temporary directory goes, and the exit status says a clean stop.
        previous = signal.signal(signal.SIGTERM, _interrupt)
        try:
            server.run()
        except KeyboardInterrupt:
            pass
        except SystemExit:  # uvicorn's way of saying it could not start; it has logged why
            if server.started:
                raise
            print(f"g2v serve: could not listen on {opts.host}:{opts.port}", file=sys.stderr)
            return 1
        finally:
            signal.signal(signal.SIGTERM, previous)
    finally:
        service.close()
    return 0


def _announce(opts: ServeOptions, service: "MotionService") -> None:
    host = f"[{opts.host}]" if ":" in opts.host else opts.host
    url = f"http://{host}:{opts.port}"
    print(f"g2v serve: translator {service.models['translator'][:8]} at {service.gen.fps:g} fps, skeleton of "
          f"{service.clip}, {opts.workers} worker(s); {url} (API docs: {url}/docs); Ctrl-C stops", flush=True)
    if opts.host not in LOOPBACK:
        print(f"g2v serve: warning: listening on {opts.host}: anyone who can reach port {opts.port} of this "
              "machine can make motion (no authentication, no TLS), read the model keys and the skeleton, and "
              "keep the CPUs busy", file=sys.stderr, flush=True)


def _interrupt(signum, frame):
    raise KeyboardInterrupt
