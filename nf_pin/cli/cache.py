"""``nf-pin cache --list`` / ``--clear``: the T-S models ``simulate``, ``animate`` and ``reproduce`` identify and keep.

Without ``--model`` the NF controllers identify a model of the arm once and keep it in the cache
folder (:func:`nf_pin.identification.models.cache_dir`: ``$NF_PIN_CACHE``, else
``$XDG_CACHE_HOME/nf-pin``, else ``~/.cache/nf-pin``). ``--list`` prints each cached model (arm,
rules, fit, kappa, its identify verdict, size); ``--clear`` deletes them (nf-pin's own
``ts-*.npz`` files only), so that the next run identifies again.
"""

from __future__ import annotations

import argparse

from nf_pin.cli.common import print_json
from nf_pin.identification.models import cache_dir, cached_models, clear_cache

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    what = parser.add_mutually_exclusive_group()
    what.add_argument("--list", action="store_true", help="list the cached T-S models (the default)")
    what.add_argument("--clear", action="store_true", help="delete the cached T-S models")
    parser.add_argument("--json", action="store_true", help="print the list (or the deleted files) as JSON")


def run(args: argparse.Namespace) -> int:
    folder = cache_dir()
    if args.clear:
        removed = clear_cache(folder)
        if args.json:
            print_json({"folder": str(folder), "removed": [str(p) for p in removed]})
        else:
            print(f"removed {len(removed)} cached model(s) from {folder}")
        return 0
    entries = cached_models(folder)
    if args.json:
        print_json({"folder": str(folder), "models": [e.to_dict() for e in entries]})
        return 0
    print(f"{len(entries)} cached T-S model(s) in {folder}" + (":" if entries else ""))
    for e in entries:
        verdict = {True: "usable", False: "NOT usable", None: "verdict not recorded"}[e.usable]
        print(f"  {e.path.name}  {e.arm}, {e.rules} rules, {e.fit} fit, kappa {e.kappa:g}, {verdict}, "
              f"{e.size / 1e3:.0f} kB" if e.kappa is not None else f"  {e.path.name}  {e.arm}, {verdict}")
    return 0
