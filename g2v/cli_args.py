"""The arguments that pick a run, shared by every command that takes them (`g2v run`, `status`, ...,
`g2v experiment`), so they are spelled and documented once."""
from __future__ import annotations

import argparse


def plan_args(p: argparse.ArgumentParser, until: bool = True, set_help: str = "override one param (repeatable)",
              until_help: str = "stop after STAGE (and what it needs)") -> None:
    p.add_argument("--params", metavar="FILE", help="params file (default: ./params.yaml, else the defaults)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help=set_help)
    p.add_argument("--store", default=None, help="artifact store (default: ./artifacts or $G2V_STORE)")
    if until:
        p.add_argument("--until", metavar="STAGE", help=until_help)
