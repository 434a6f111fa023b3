"""Which source made an output: a content hash of the engine's Python and Warp sources, and
the git commit when warpdem runs from a git checkout, so that a result in results/ names the
code that produced it."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess

import warpdem
import warpdem.kernels


def _source_files() -> list[tuple[str, str]]:
    """(name, path) of every .py of the package and of its kernels, named as in the source tree
    (warpdem/..., kernels/...) however warpdem is installed."""
    pkg = os.path.dirname(os.path.abspath(warpdem.__file__))
    kdir = os.path.dirname(os.path.abspath(warpdem.kernels.__file__))
    files = []
    for top, prefix in ((pkg, "warpdem"), (kdir, "kernels")):
        for root, dirs, names in os.walk(top):
            dirs[:] = sorted(d for d in dirs if d != "__pycache__" and os.path.join(root, d) != kdir)
            for n in sorted(names):
                if n.endswith(".py"):
                    path = os.path.join(root, n)
                    files.append((prefix + "/" + os.path.relpath(path, top).replace(os.sep, "/"), path))
    return sorted(files)


def source_sha256() -> str:
    """SHA-256 over the names and bytes of the package's and kernels' .py files: equal for two
    runs exactly when their engine, experiment and I/O code are the same."""
    h = hashlib.sha256()
    for name, path in _source_files():
        with open(path, "rb") as f:
            data = f.read()
        h.update(f"{name}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()


def _git(root: str, *args: str) -> str | None:
    try:
        r = subprocess.run(["git", "-C", root, *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def git_commit(root: str | None = None) -> tuple[str, bool]:
    """(commit, changed): the HEAD of the git checkout whose top is `root` (default: the folder
    holding the running package's warpdem/ and kernels/), with changed = True when its warpdem/
    or kernels/ differ from that commit; ("", False) for an installed package or without git."""
    root = root or os.path.dirname(os.path.dirname(os.path.abspath(warpdem.__file__)))
    if not os.path.isdir(os.path.join(root, "kernels")):
        return "", False
    top = _git(root, "rev-parse", "--show-toplevel")
    if top is None or os.path.realpath(top) != os.path.realpath(root):
        return "", False
    commit = _git(root, "rev-parse", "HEAD")
    if not commit:
        return "", False
    status = _git(root, "status", "--porcelain", "--", "warpdem", "kernels")
    return commit, bool(status) if status is not None else True


def provenance() -> dict:
    """The output attributes naming the source: source_sha256, and source_commit (the git
    commit, "+changes" appended when warpdem/ or kernels/ differ from it; "" outside a
    checkout)."""
    commit, changed = git_commit()
    return {"source_sha256": source_sha256(), "source_commit": commit + ("+changes" if changed else "")}


def source_text(attrs) -> str:
    """'COMMIT, sha256 HASH16' of provenance()'s attributes."""
    return f"{attrs.get('source_commit') or 'not a git checkout'}, sha256 {str(attrs['source_sha256'])[:16]}"


def resumed_with(earlier, now: dict, step: int) -> str | None:
    """The output's `resumed_with_source` (JSON list of 'step N: source') once a resume at
    `step` runs other code than the output's `earlier` attributes name; None for the same code.
    The first entry names the code of step 0 (when the earlier attributes name one)."""
    if earlier.get("source_sha256") == now["source_sha256"]:
        return None
    parts = json.loads(earlier.get("resumed_with_source", "[]"))
    if not parts and "source_sha256" in earlier:
        parts.append(f"step 0: {source_text(earlier)}")
    return json.dumps(parts + [f"step {step}: {source_text(now)}"])


SOURCE_KEYS = ("source_sha256", "source_commit", "resumed_with_source")


def describe(attrs) -> str | None:
    """The line of `warpdem info` that names the source (None for a file written without it)."""
    return f"  source {source_text(attrs)}" if "source_sha256" in attrs else None
