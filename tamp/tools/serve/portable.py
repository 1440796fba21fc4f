"""Answers that name no server path: :class:`Portable` rewrites server paths to what clients
know (``inline:`` for the request's own files, ``package://example-robot-data/...``, paths
relative to a data root or the project folder, ``<site-packages>``, ``<python>``).
"""

from __future__ import annotations

import json
import os
import site
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path

from tamp.formats.paths import PACKAGE_SCHEME, example_robot_data_share
from tamp.tools.serve.published import PROJECT_ROOT, Published

__all__ = ["Portable"]


def _python_folders() -> list[str]:
    folders = set()
    with_site: list[str] = getattr(site, "getsitepackages", lambda: [])()
    for p in [
        *with_site,
        sysconfig.get_paths().get("purelib"),
        sysconfig.get_paths().get("platlib"),
    ]:
        if p:
            folders.add(str(Path(p).resolve()))
    return sorted(folders)


@dataclass(frozen=True)
class Portable:
    """Rewrites server paths in answer texts (see the module docstring).

    Attributes:
        replacements: ``(server prefix, portable prefix)``, longest prefix first.
    """

    replacements: tuple[tuple[str, str], ...]

    @classmethod
    def of(cls, published: Published, request_folder: Path | None = None) -> Portable:
        pairs: list[tuple[str, str]] = []
        if request_folder is not None:
            pairs.append((f"{request_folder}{os.sep}", "inline:"))
            pairs.append((f"{request_folder.resolve()}{os.sep}", "inline:"))
        share = example_robot_data_share()
        if share is not None:
            pairs.append((f"{share}{os.sep}", f"{PACKAGE_SCHEME}example-robot-data/"))
        pairs += [(f"{r}{os.sep}", "") for r in published.data_roots]
        pairs.append((f"{PROJECT_ROOT}{os.sep}", ""))
        pairs += [(f"{p}{os.sep}", "<site-packages>/") for p in _python_folders()]
        pairs.append((f"{Path(sys.prefix).resolve()}{os.sep}", "<python>/"))
        pairs.sort(key=lambda kv: -len(kv[0]))
        return cls(tuple(pairs))

    def text(self, text: str) -> str:
        """``text`` with every server prefix replaced."""
        for server, portable in self.replacements:
            if server in text:
                text = text.replace(server, portable)
        return text

    def json_bytes(self, body: bytes) -> bytes:
        """A JSON answer's bytes with every server prefix replaced (in its strings)."""
        text = body.decode("utf-8")
        for server, portable in self.replacements:
            escaped = json.dumps(server)[1:-1]
            if escaped in text:
                text = text.replace(escaped, json.dumps(portable)[1:-1])
        return text.encode("utf-8")
