"""``tamp objects``: list the catalogue objects with their size and volume."""

from __future__ import annotations

import argparse

__all__ = ["register", "run"]


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "objects",
        help="list the catalogue objects",
        description="List the catalogue objects: name, extents (mm), volume (cm^3), description.",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from midlevel.catalogue import CATALOGUE

    rows = []
    for name, entry in CATALOGUE.items():
        ext = " x ".join(f"{1000 * e:.0f}" for e in entry.extents)
        rows.append((name, ext, f"{entry.volume * 1e6:.1f}", entry.description))
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    print(f"{'name':<{widths[0]}}  {'extents mm':<{widths[1]}}  {'cm^3':>{widths[2]}}  description")
    for name, ext, vol, desc in rows:
        print(f"{name:<{widths[0]}}  {ext:<{widths[1]}}  {vol:>{widths[2]}}  {desc}")
    return 0
