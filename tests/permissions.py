"""Whether this process is refused writing where permissions forbid it (root is not)."""

from __future__ import annotations

import functools
import tempfile
from pathlib import Path

__all__ = ["permissions_enforced"]


@functools.cache
def permissions_enforced() -> bool:
    """True when writing into a read-only (0o555) folder raises PermissionError."""
    with tempfile.TemporaryDirectory() as tmp:
        probe = Path(tmp) / "probe"
        probe.mkdir()
        probe.chmod(0o555)
        try:
            (probe / "x").write_bytes(b"")
        except PermissionError:
            return True
        else:
            return False
        finally:
            probe.chmod(0o755)
