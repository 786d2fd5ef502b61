"""What every request goes through before and after the models: a body-size limit, the choice between BVH and
JSON, and errors as one line ({"error": "..."}) whatever raised them."""
from __future__ import annotations

import json

from g2v.serve.motion import RequestError

FORMATS = ("json", "bvh")
_MEDIA = {"application/json": "json", "application/*": "json", "*/*": "json", "text/plain": "bvh", "text/*": "bvh"}


class BodyLimit:
    """ASGI middleware: a request body over `max_bytes` gets 413 before anything parses it.

    uvicorn sets no limit of its own; without one a client could make the service hold any amount of memory.
    A declared Content-Length is refused at once; a chunked body is counted as it arrives.
    """

    def __init__(self, app, max_bytes: int):
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.max_bytes:
            return await self._refuse(send, int(declared))
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                return await self._refuse(send, None)
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        replayed = False

        async def replay():
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()  # after the body: only the disconnect, which the app may wait for

        await self.app(scope, replay, send)

    async def _refuse(self, send, declared: int | None) -> None:
        size = f"{declared} bytes" if declared is not None else f"over {self.max_bytes} bytes"
        await send_error(send, 413, f"the body is {size}; this service takes at most {self.max_bytes} bytes")


async def send_error(send, status: int, message: str) -> None:
    body = json.dumps({"error": message}, separators=(",", ":")).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                            # The rest of an oversized body is not read: the connection cannot be reused.
                            (b"connection", b"close")]})
    await send({"type": "http.response.body", "body": body})


def answer_format(query: str | None, accept: str | None) -> str:
    """'bvh' or 'json': ?format= when given, else the Accept header (text/plain -> BVH), else JSON."""
    if query is not None:
        if query not in FORMATS:
            raise RequestError(f"format: expected one of {', '.join(FORMATS)}, got {query!r}")
        return query
    if not accept:
        return "json"
    best, best_q = None, 0.0
    for part in accept.split(","):
        media, *options = [p.strip() for p in part.split(";")]
        q = 1.0
        for option in options:
            name, _, value = option.partition("=")
            if name.strip() == "q":
                try:
                    q = float(value)
                except ValueError:
                    q = 0.0
        kind = _MEDIA.get(media.lower())
        if kind is not None and q > best_q:  # ties keep the earlier entry
            best, best_q = kind, q
    if best is None:
        raise RequestError(f"cannot answer with {accept!r}: this service answers application/json, or a BVH as "
                           "text/plain", status=406)
    return best


def validation_error(errors: list[dict], fields: dict[str, tuple[str, ...]],
                     content_type: str | None = None) -> tuple[int, str]:
    """FastAPI's list of validation errors -> (status, one line). `fields`: model location -> its fields, to
    name the allowed ones when a field is unknown; `content_type`: the request's, to say why a body was not
    read as JSON."""
    first = errors[0]
    kind = first.get("type", "")
    where = _location(first.get("loc", ()))
    more = f" (and {len(errors) - 1} more problems)" if len(errors) > 1 else ""
    if kind == "json_invalid":
        reason = (first.get("ctx") or {}).get("error", "malformed")
        return 400, f"the body is not valid JSON: {reason}"
    if kind == "missing" and where == "":
        return 422, 'the body must be a JSON object: {"text": ...} or {"words": [...]}'
    if kind == "extra_forbidden":
        parent, _, name = where.rpartition(".")
        allowed = fields.get(_model_of(parent), ())
        hint = f" (fields: {', '.join(allowed)})" if allowed else ""
        return 422, f"unknown field '{where}'{hint}{more}"
    if where == "" and content_type and content_type.split(";")[0].strip().lower() != "application/json":
        # FastAPI reads a body as JSON only when it says so (or says nothing); `curl -d` says it is a form.
        return 415, f"the body must be JSON, sent with Content-Type: application/json (not {content_type})"
    if where == "":
        return 422, f"the body must be a JSON object: {first.get('msg', 'invalid')}{more}"
    return 422, f"{where}: {first.get('msg', 'invalid')}{more}"


def _location(loc) -> str:
    """('body', 'words', 2, 'start') -> 'words[2].start'; ('query', 'format') -> 'format'."""
    out = ""
    for part in list(loc)[1:] if loc and loc[0] in ("body", "query", "header", "path") else list(loc):
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _model_of(parent: str) -> str:
    """'words[2]' -> 'words[]', the key under which a list item's fields are given; '' stays the top level."""
    return parent.split("[")[0] + "[]" if parent.endswith("]") else parent
