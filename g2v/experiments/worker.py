"""One point's stages in a child process: `python -m g2v.experiments.worker` < job.json.

The parallel path runs each point in its own process rather than in a thread of the parent: the training
loops seed torch's global generator (seed_everything) and nn.Dropout and weight initialisation draw from it,
and that generator is shared by every thread of a process, so two points training side by side in threads
would interleave their random streams and their results would depend on timing. A process also escapes the
GIL. Two workers that need the same stage meet at the store's per-key file lock: one computes, the other
waits and then finds the artifact finished.

The job (stdin, JSON): {"params": the point's full params, "store": dir, "until": stage or null}. The child
plans the point itself, just before running it, so the keys it runs under are those of the code as it is then
(an experiment can last hours). Each stage's outcome is one stdout line "G2V-STAGE {json}" (stage, key,
status, seconds); a failure is one stderr line "G2V-ERROR message" and exit status 1.
"""
from __future__ import annotations

import json
import sys

STAGE_PREFIX = "G2V-STAGE "
ERROR_PREFIX = "G2V-ERROR "


def run_job(job: dict) -> None:
    from g2v.engine.plan import build_plan
    from g2v.engine.runner import run_stages
    from g2v.engine.location import open_store

    def report(r) -> None:
        line = {"stage": r.stage, "key": r.key, "status": r.status, "seconds": round(r.seconds, 3)}
        print(STAGE_PREFIX + json.dumps(line), flush=True)

    store = open_store(job["store"], job["params"].get("runtime"))
    run_stages(build_plan(job["params"], store, until=job.get("until")), report=report)


def main() -> int:
    try:
        run_job(json.load(sys.stdin))
    except KeyboardInterrupt:
        print(ERROR_PREFIX + "interrupted", file=sys.stderr, flush=True)
        return 130
    except Exception as e:  # the parent reports it as the point's failure, in one line
        print(ERROR_PREFIX + f"{type(e).__name__}: {e}".replace("\n", " "), file=sys.stderr, flush=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
