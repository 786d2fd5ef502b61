"""Locks and claims that work across machines: lease objects with an expiry, renewed while their holder lives.

A lock named N is a folder of generations, `.locks/N/<generation>`: the highest one says who holds it. To take
the lock, a process creates generation g+1 with a create-only write; of two processes that try at once, exactly
one succeeds (the backend decides, see g2v/engine/objects.py), and the other waits. The holder rewrites its own
generation every third of the lease to push the expiry on; on release it marks it released. A holder that
crashes stops renewing, and once its expiry has passed the next process takes generation g+1 over it. Older
generations are deleted by whoever holds the lock; deleting them never changes which generation is highest.

Expiry times are the holder's wall clock: machines sharing a store should keep their clocks within a fraction of
the lease (NTP does); `runtime.lease_seconds` sets it.

A claim (the artifacts a run reads or writes, which gc must leave alone) is an object of its own with an expiry,
renewed the same way; gc ignores and removes claims whose expiry has passed.
"""
from __future__ import annotations

import contextlib
import json
import os
import socket
import threading
import time
import uuid
from typing import Iterator

from g2v.engine.objects import Objects

GEN_DIGITS = 12


def _owner() -> str:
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


def _body(owner: str, seconds: float, released: bool = False, **extra) -> bytes:
    return json.dumps({"owner": owner, "expires": time.time() + seconds, "released": released,
                       **extra}).encode()


def _free(data: bytes | None) -> bool:
    """Whether a generation's holder has let go: released, expired, or unreadable (a torn write)."""
    if data is None:
        return True
    try:
        lease = json.loads(data)
        return bool(lease.get("released")) or float(lease["expires"]) < time.time()
    except (ValueError, KeyError, TypeError, AttributeError):
        return True


@contextlib.contextmanager
def lease_lock(objects: Objects, name: str, seconds: float, poll: float = 0.25,
               on_acquire=None) -> Iterator[None]:
    """Holds lock `name` for the block; waits (polling) while someone else's lease is live."""
    folder = f".locks/{name}"
    owner = _owner()
    while True:
        gens = sorted(objects.listing(folder))
        top = gens[-1] if gens else None
        current = int(top.rsplit("/", 1)[-1]) if top else -1
        data = None
        if top is not None:
            try:
                data = objects.read(top)
            except FileNotFoundError:
                continue  # its holder was cleaning up: look again
        if _free(data):
            mine = f"{folder}/{current + 1:0{GEN_DIGITS}d}"
            if objects.create(mine, _body(owner, seconds)):
                break
        time.sleep(poll)
    renewer = Renewer(lambda: objects.write(mine, _body(owner, seconds)), seconds / 3)
    try:
        objects.delete(gens)  # older generations: only the highest one counts
        if on_acquire is not None:
            on_acquire()
        yield
    finally:
        renewer.stop()
        objects.write(mine, _body(owner, 0, released=True))


@contextlib.contextmanager
def lease_claim(objects: Objects, entries: list, seconds: float) -> Iterator[None]:
    """An object listing `entries` that gc honours while its expiry is renewed."""
    owner = _owner()
    rel = f".claims/{owner.replace(':', '-')}.json"
    objects.write(rel, _body(owner, seconds, entries=entries))
    renewer = Renewer(lambda: objects.write(rel, _body(owner, seconds, entries=entries)), seconds / 3)
    try:
        yield
    finally:
        renewer.stop()
        objects.delete([rel])


def live_lease_claims(objects: Objects) -> set[tuple[str, str]]:
    """(stage, key prefix) of every live claim; expired ones are deleted. Call it holding the store lock."""
    claimed: set[tuple[str, str]] = set()
    rels = sorted(objects.listing(".claims"))
    dead = []
    for rel, data in objects.read_many(rels).items():
        if _free(data):
            dead.append(rel)
            continue
        try:
            claimed.update((s, k) for s, k in json.loads(data)["entries"])
        except (ValueError, KeyError, TypeError):
            dead.append(rel)
    objects.delete(dead)
    return claimed
