"""The action of ``tamp objects`` (:mod:`tamp.tools.commands.objects`): the catalogue objects
and the fixtures, one line each."""

from __future__ import annotations

import argparse

from midlevel.catalogue import CATALOGUE, FIXTURES

__all__ = ["run"]


def _mm(extents) -> str:
    return " x ".join(f"{1000 * e:.0f}" for e in extents)


def run(args: argparse.Namespace) -> int:
    rows = [
        (name, _mm(e.extents), f"{e.volume * 1e6:.1f}", e.description)
        for name, e in CATALOGUE.items()
    ]
    rows += [
        (
            name,
            _mm(e.extents),
            f"{e.volume * 1e6:.1f}",
            f"fixture: {e.description}"
            + (
                f"; inside {_mm(e.inside[:2])} mm, walls {1000 * e.inside[2]:.0f} mm above a "
                f"{1000 * e.floor:.0f} mm floor"
                if e.inside is not None
                else ""
            ),
        )
        for name, e in FIXTURES.items()
    ]
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    print(f"{'name':<{widths[0]}}  {'extents mm':<{widths[1]}}  {'cm^3':>{widths[2]}}  description")
    for name, ext, vol, desc in rows:
        print(f"{name:<{widths[0]}}  {ext:<{widths[1]}}  {vol:>{widths[2]}}  {desc}")
    return 0
