"""Locks and claims that work across machines: lease objects with a duration, renewed while their holder lives.

A lock named N is a folder of generations, `.locks/N/<generation>`: the highest one says who holds it. To take
the lock, a process creates generation g+1 with a create-only write; of two processes that try at once, exactly
one succeeds (the backend decides, see g2v/engine/objects.py), and the other waits. The holder rewrites its own
generation every third of its lease (`runtime.lease_seconds`) with a renewal count, so the object changes (a
new ETag) at every renewal; on release it marks it released. Generations are never deleted from the top: the
holder of g+1 deletes those below it, which never changes which generation is highest.

When has a holder's lease run out? Not by comparing the expiry it wrote with this machine's clock: two
machines' clocks disagree, and a lease judged by them could be taken early. A waiter reads the holder's lease
length from the object and times it on its own monotonic clock from the moment it first saw the object as it
is now; once that long has passed with no renewal (the object unchanged), the holder is taken for dead. A
waiter therefore never takes a lease before the holder's own expiry, whatever the clocks say, and at most a
third of a lease plus a poll later than it could have.

A process that stalls between seeing a free generation g and creating g+1 could, in principle, create g+1 after
other processes went through g+1 and g+2 (g+1 deleted by g+2's holder). So after its create succeeds, the
taker lists the folder again and holds the lock only if its generation is the highest; otherwise it removes
its own and waits again.

A claim (the artifacts a run reads or writes, which gc must leave alone) is an object of its own, renewed the
same way. gc must decide in one look, so there the writer's expiry is compared with this machine's clock, with
one more lease length of grace: a claim is dropped only when its holder has missed every renewal of a whole
lease past its expiry, which a clock skew smaller than the lease cannot fake.
"""
from __future__ import annotations

import contextlib
import json
import os
import socket
import threading
import time
from typing import Iterator

from g2v.engine.objects import Objects

GEN_DIGITS = 12


def _owner() -> str:
    import uuid
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


class Renewer:
    """A daemon thread that calls `renew` every `every` seconds until stopped."""

    def __init__(self, renew, every: float):
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, args=(renew, every), daemon=True)
        self._thread.start()

    def _loop(self, renew, every: float) -> None:
        while not self._stop.wait(every):
            try:
                renew()
            except Exception:
                pass  # a lost request: the next one may get through before the lease runs out

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


class _Body:
    """What a lease object says; `renewals` makes every rewrite a different object."""

    def __init__(self, owner: str, seconds: float, **extra):
        self.owner, self.seconds, self.extra, self.renewals = owner, float(seconds), extra, 0

    def encode(self, released: bool = False) -> bytes:
        now = time.time()
        return json.dumps({"owner": self.owner, "seconds": self.seconds, "renewals": self.renewals,
                           "written_unix": round(now, 3), "expires": round(now + self.seconds, 3),
                           "released": released, **self.extra}).encode()

    def renewed(self) -> bytes:
        self.renewals += 1
        return self.encode()


def _parse(data: bytes | None, default_seconds: float) -> tuple[bool, float]:
    """(released, lease length in seconds) of a generation's object. An unreadable one (a torn write on a
    filesystem without atomic writes) counts as held for `default_seconds`: better late than two holders."""
    try:
        lease = json.loads(data)
        return bool(lease.get("released")), float(lease.get("seconds", default_seconds))
    except (ValueError, TypeError, AttributeError):
        return False, default_seconds


def _generation(rel: str) -> int:
    return int(rel.rsplit("/", 1)[-1])


@contextlib.contextmanager
def lease_lock(objects: Objects, name: str, seconds: float, poll: float | None = None,
               on_acquire=None) -> Iterator[None]:
    """Holds lock `name` for the block; waits (polling) while someone else's lease is live."""
    folder = f".locks/{name}"
    body = _Body(_owner(), seconds)
    poll = poll if poll is not None else min(1.0, max(0.1, seconds / 12))
    watched = None    # ((generation's path, tag), first seen on the monotonic clock, (released, seconds))
    while True:
        gens = {rel: st for rel, st in objects.listing(folder).items() if rel.rsplit("/", 1)[-1].isdigit()}
        top = max(gens, key=_generation) if gens else None
        free = top is None
        if top is not None:
            seen = (top, gens[top].tag)
            if watched is None or watched[0] != seen:   # a new holder, or a renewal: the clock starts again
                try:
                    data = objects.read(top)
                except FileNotFoundError:
                    continue  # its holder was cleaning up: look again
                watched = (seen, time.monotonic(), _parse(data, seconds))
            released, length = watched[2]
            free = released or time.monotonic() - watched[1] >= length
        if free:
            mine = f"{folder}/{(_generation(top) if top else -1) + 1:0{GEN_DIGITS}d}"
            if objects.create(mine, body.encode()):
                now = {rel for rel in objects.listing(folder) if rel.rsplit("/", 1)[-1].isdigit()}
                if not now or max(now, key=_generation) == mine:
                    break
                objects.delete([mine])   # a stalled look: others went past this generation meanwhile
            continue   # someone else took it (or it moved on): look again at once
        time.sleep(poll)
    renewer = Renewer(lambda: objects.write(mine, body.renewed()), seconds / 3)
    try:
        objects.delete([rel for rel in now if rel != mine])  # older generations: only the highest one counts
        if on_acquire is not None:
            on_acquire()
        yield
    finally:
        renewer.stop()
        objects.write(mine, body.encode(released=True))


@contextlib.contextmanager
def lease_claim(objects: Objects, entries: list, seconds: float) -> Iterator[None]:
    """An object listing `entries` that gc honours while it is renewed."""
    body = _Body(_owner(), seconds, entries=entries)
    rel = f".claims/{body.owner.replace(':', '-')}.json"
    objects.write(rel, body.encode())
    renewer = Renewer(lambda: objects.write(rel, body.renewed()), seconds / 3)
    try:
        yield
    finally:
        renewer.stop()
        objects.delete([rel])


def _claim_dead(data: bytes, now: float) -> bool:
    try:
        claim = json.loads(data)
        return bool(claim.get("released")) or now > float(claim["expires"]) + float(claim["seconds"])
    except (ValueError, KeyError, TypeError, AttributeError):
        return True


def live_lease_claims(objects: Objects) -> set[tuple[str, str]]:
    """(stage, key prefix) of every live claim; dead ones are deleted. Call it holding the store lock."""
    claimed: set[tuple[str, str]] = set()
    rels = sorted(objects.listing(".claims"))
    dead = []
    now = time.time()
    for rel, data in objects.read_many(rels).items():
        if _claim_dead(data, now):
            dead.append(rel)
            continue
        try:
            claimed.update((s, k) for s, k in json.loads(data)["entries"])
        except (ValueError, KeyError, TypeError):
            dead.append(rel)
    objects.delete(dead)
    return claimed
