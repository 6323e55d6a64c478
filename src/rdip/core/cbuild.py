"""Build portable C99 sources (the rig side of the link, the exported controller) into a shared
library with the machine's C compiler, to exercise them from Python through ctypes.

The library is cached by the SHA-256 of the sources and flags (under the native-code cache,
`cache_dir`), so a test suite compiles each source set once. The flags hold the code to
strict C99 (`-std=c99 -pedantic -Wall -Wextra -Werror`): what a microcontroller toolchain
accepts.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from rdip.core.errors import RdipError

STRICT_C99 = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2")


class BuildError(RdipError):
    """The C compiler is missing or rejected the sources (its first lines of output)."""


def cache_dir() -> Path:
    """The native-code cache: $RDIP_JIT_CACHE, else $XDG_CACHE_HOME/rdip/native."""
    base = os.environ.get("XDG_CACHE_HOME", str(Path.home() / ".cache"))
    return Path(os.environ.get("RDIP_JIT_CACHE", Path(base) / "rdip" / "native"))


def compiler() -> str | None:
    """The C compiler to use ($CC or cc), or None when there is none."""
    cc = os.environ.get("CC", "cc")
    return shutil.which(cc)


def build_library(
    sources: list[Path], name: str, flags: tuple[str, ...] = STRICT_C99
) -> ctypes.CDLL:
    """Compile `sources` (.c files; headers next to them) into lib<name>_<hash>.so and load it."""
    cc = compiler()
    if cc is None:
        raise BuildError("no C compiler found (set CC or install cc)")
    sources = [Path(s) for s in sources]
    h = hashlib.sha256(" ".join(flags).encode())
    for s in sources:
        h.update(s.name.encode())
        h.update(s.read_bytes())
        for hdr in sorted(s.parent.glob("*.h")):
            h.update(hdr.name.encode())
            h.update(hdr.read_bytes())
    lib_path = cache_dir() / f"lib{name}_{h.hexdigest()[:16]}.so"
    if not lib_path.exists():
        lib_path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "lib.so"
            cmd = [cc, *flags, "-shared", "-fPIC", *map(str, sources), "-o", str(out)]
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                first = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[:8])
                raise BuildError(f"{name}: the C compiler failed:\n{first}")
            tmp_dst = lib_path.with_name(lib_path.name + f".{os.getpid()}.tmp")
            shutil.copyfile(out, tmp_dst)
            os.replace(tmp_dst, lib_path)
    return ctypes.CDLL(str(lib_path))
