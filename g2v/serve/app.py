"""The FastAPI application of `g2v serve`: POST /generate, GET /health, GET /skeleton, and /docs from FastAPI.

A request is parsed and checked on the event loop (well under a millisecond). Its gesture tokens come from the
Batcher's thread, which decodes every request waiting at once (g2v/serve/batching.py): one pass for 8
utterances took about twice the CPU time of a pass for one (24 against 11 ms, default-size translator). The rest of its answer (decoding the
tokens, smoothing, the JSON or BVH) is made on a pool of `workers` threads, while the batcher decodes the next
requests. Torch runs on a single intra-op thread (server.py sets that): an utterance is a chain of tiny GRU
steps, which a second thread only slows down, and the second core goes to the other threads.
"""
from __future__ import annotations

import asyncio
import logging
from concurrent.futures import ThreadPoolExecutor
from contextlib import asynccontextmanager
from typing import Literal

import pydantic_core
from fastapi import FastAPI, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, PlainTextResponse, Response
from starlette.exceptions import HTTPException

from g2v.serve.batching import Batcher
from g2v.serve.http import BodyLimit, answer_format, validation_error
from g2v.serve.motion import MotionService, RequestError
from g2v.serve.schemas import ErrorBody, GenerateRequest, Health, Motion, TimedWord

log = logging.getLogger("g2v.serve")

MAX_BODY_BYTES = 64 * 1024   # about 1,000 timed words: far past the longest utterance the service takes
MAX_BATCH = 16               # utterances per pass of the translator (the service allows 64 connections)
BVH_MEDIA = "text/plain; charset=utf-8"

DESCRIPTION = """\
Gestures for what an agent is about to say. POST an utterance (plain text, or words with their times from the
TTS engine) to **/generate**: the answer is the motion as JSON (per-frame joint rotations as quaternions, and the
gesture tokens with their times), or as a BVH file with `Accept: text/plain` or `?format=bvh`. Every bad request
gets a 4xx status and `{"error": "<one line>"}`.
"""

_ERRORS = {status: {"model": ErrorBody, "description": why} for status, why in (
    (400, "the body is not valid JSON"),
    (406, "the Accept header names neither application/json nor text/plain"),
    (413, "the body is over the size limit"),
    (415, "the body is not sent as application/json"),
    (422, "no words, times that do not increase, longer than the service's bound, unknown or wrong fields"),
    (500, "the models failed on this utterance (the service goes on)"),
)}


def create_app(service: MotionService, workers: int = 2, max_body_bytes: int = MAX_BODY_BYTES,
               max_batch: int = MAX_BATCH, batch_window_s: float = 0.0) -> FastAPI:
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="g2v-motion")
    batcher = Batcher(service.tokens, max_batch=max_batch, window_s=batch_window_s, name="g2v-tokens")

    @asynccontextmanager
    async def lifespan(_app):
        try:
            yield
        finally:
            batcher.close()
            pool.shutdown(wait=True, cancel_futures=True)

    app = FastAPI(title="g2v serve", description=DESCRIPTION, version="1", lifespan=lifespan)
    app.state.batcher = batcher
    app.add_middleware(BodyLimit, max_bytes=max_body_bytes)
    fields = {"": tuple(GenerateRequest.model_fields), "words[]": tuple(TimedWord.model_fields)}

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError):
        return _error(*validation_error(list(exc.errors()), fields, request.headers.get("content-type")))

    @app.exception_handler(RequestError)
    async def refused(_request: Request, exc: RequestError):
        return _error(exc.status, str(exc))

    @app.exception_handler(HTTPException)
    async def http_error(request: Request, exc: HTTPException):
        if exc.status_code == 404:
            line = f"no such endpoint: {request.method} {request.url.path} (see /docs)"
        elif exc.status_code == 405:
            line = f"{request.url.path} does not take {request.method} (see /docs)"
        else:
            line = str(exc.detail)
        return _error(exc.status_code, line, exc.headers)

    @app.exception_handler(Exception)
    async def failed(_request: Request, exc: Exception):
        # A bug outside the models (they are caught below): one line to the client; Starlette then logs the
        # traceback and the server goes on.
        return _error(500, f"internal error: {type(exc).__name__}: {exc}")

    @app.post("/generate", response_model=Motion, responses={
        200: {"content": {"text/plain": {"schema": {"type": "string"}}},
              "description": "the motion: JSON (below), or a BVH file as text/plain"},
        **_ERRORS})
    async def generate(body: GenerateRequest, request: Request,
                       format: Literal["json", "bvh"] | None = Query(
                           None, description="bvh or json; without it, the Accept header decides (text/plain: "
                                             "BVH), and JSON is the default")):
        """An utterance -> its motion, made by the run's models (the same motion `g2v generate` makes)."""
        kind = answer_format(format, request.headers.get("accept"))
        if (body.text is None) == (body.words is None):
            raise RequestError("give either 'text' or 'words'" if body.text is None
                               else "give 'text' or 'words', not both")
        if body.text is not None:
            utterance = service.from_text(body.text)
        else:
            utterance = service.from_words([(w.word, w.start, w.end) for w in body.words])
        params = service.settings(body.strategy, body.temperature, body.seed)
        try:
            tokens = await asyncio.wrap_future(batcher.submit(service.job(utterance, params)))
            data = await asyncio.get_running_loop().run_in_executor(pool, _answer, service, kind, utterance, params,
                                                                    tokens)
        except Exception as e:  # the models failed on this one utterance: say so and keep serving
            log.exception("generation failed")
            raise RequestError(f"the models failed on this utterance: {type(e).__name__}: {e}", 500) from None
        return Response(data, media_type=BVH_MEDIA if kind == "bvh" else "application/json")

    @app.get("/health", response_model=Health)
    async def health():
        """The models in use (artifact keys), the frame rate, the skeleton and the defaults of /generate."""
        return service.health()

    @app.get("/skeleton", response_class=PlainTextResponse, responses={
        200: {"content": {"text/plain": {"schema": {"type": "string"}}},
              "description": "the HIERARCHY section of every BVH /generate answers"}})
    async def skeleton():
        """The BVH hierarchy alone: joint names, offsets and channel orders of the motion /generate makes."""
        return PlainTextResponse(service.hierarchy)

    return app


def _answer(service: MotionService, kind: str, utterance, params: dict, tokens: list[int]) -> bytes:
    """The body of one answer from its tokens, made on a worker thread. The JSON is written once by
    pydantic_core rather than through FastAPI's response model (validate, then serialise again), which saves
    about 1 ms an answer. The tests check the answers against the schema instead."""
    if kind == "bvh":
        return service.bvh(utterance, params, tokens)
    return pydantic_core.to_json(service.rotations(utterance, params, tokens))


def _error(status: int, line: str, headers: dict | None = None) -> JSONResponse:
    return JSONResponse({"error": " ".join(line.split())}, status_code=status, headers=headers)
