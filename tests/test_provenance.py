"""An output names the source that wrote it (warpdem.io.provenance): the content hash of the
package's and kernels' .py files, and the git commit of a source checkout, marked when the
checkout's warpdem/ or kernels/ differ from it."""

import os
import shutil
import site
import subprocess
import sys

import pytest

from warpdem.io import provenance
from warpdem.io.output import Output, info


def test_the_hash_follows_every_byte_and_name_of_the_sources(tmp_path, monkeypatch):
    for name in ("warpdem/a.py", "kernels/b.py"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(f"# {name}\nx = 1\n")
    files = [("kernels/b.py", str(tmp_path / "kernels/b.py")), ("warpdem/a.py", str(tmp_path / "warpdem/a.py"))]
    monkeypatch.setattr(provenance, "_source_files", lambda: files)
    base = provenance.source_sha256()
    assert base == provenance.source_sha256()
    (tmp_path / "warpdem/a.py").write_text("# warpdem/a.py\nx = 2\n")
    changed = provenance.source_sha256()
    assert changed != base
    # the same bytes under another name are another source
    files[1] = ("warpdem/c.py", files[1][1])
    assert provenance.source_sha256() != changed


def test_the_running_package_hashes_its_kernels_once():
    names = [n for n, _ in provenance._source_files()]
    assert "warpdem/io/provenance.py" in names and "kernels/__init__.py" in names
    assert not any(n.startswith("warpdem/kernels/") for n in names)
    assert len(names) == len(set(names))


def test_a_source_checkout_on_the_path_hashes_the_same_sources():
    # as on the GPU machine: the repository root on sys.path, no installed warpdem (python -S
    # skips the editable install's finder; warp and numpy come from site-packages given as paths)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    code = (
        "import sys; sys.path[:0] = [sys.argv[1]]; sys.path += sys.argv[2:]\n"
        "import warpdem, warpdem.io.provenance as p\n"
        "print(warpdem.kernels.__file__); print(p.source_sha256())"
    )
    cmd = [sys.executable, "-S", "-c", code, root, *site.getsitepackages()]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    kernels_file, sha = r.stdout.split()[-2:]
    assert kernels_file == os.path.join(root, "kernels", "__init__.py")
    assert sha == provenance.source_sha256()


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_the_commit_of_a_checkout_and_its_changes(tmp_path):
    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    assert provenance.git_commit(str(tmp_path)) == ("", False)  # no kernels/ beside warpdem/
    for name in ("warpdem/a.py", "kernels/b.py", "README.md"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("x = 1\n")
    assert provenance.git_commit(str(tmp_path)) == ("", False)  # not a git checkout
    git("init", "-q")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "one")
    head = subprocess.run(["git", "-C", str(tmp_path), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    assert provenance.git_commit(str(tmp_path)) == (head, False)
    (tmp_path / "README.md").write_text("changed\n")  # outside the sources: still the commit
    assert provenance.git_commit(str(tmp_path)) == (head, False)
    (tmp_path / "kernels/b.py").write_text("x = 2\n")
    assert provenance.git_commit(str(tmp_path)) == (head, True)


def test_an_output_records_and_prints_its_source(tmp_path):
    out = Output(str(tmp_path / "run.h5"))
    attrs = {"scenario": '{"name": "p", "stirrer": {"turns": 1}}', "dt": 1e-6, **provenance.provenance()}
    out.create(attrs)
    text = info(str(tmp_path / "run.h5"))
    commit = attrs["source_commit"] or "not a git checkout"
    assert f"source {commit}, sha256 {attrs['source_sha256'][:16]}" in text


def test_a_resume_with_other_sources_lists_each_part(tmp_path):
    path = str(tmp_path / "run.h5")
    one = {"source_sha256": "1" * 64, "source_commit": "aaa"}
    two = {"source_sha256": "2" * 64, "source_commit": ""}
    out = Output(path)
    out.create({"scenario": '{"name": "p", "stirrer": {"turns": 1}}', "dt": 1e-6, "device": "cpu", **one})
    out.reopen_for_resume(0, "cpu", 100, "{}", [], dict(one))  # the same source: nothing to say
    assert "resumed with other sources" not in info(path)
    out.reopen_for_resume(0, "cpu", 200, "{}", [], two)
    text = info(path)
    assert "  source not a git checkout, sha256 2222222222222222" in text
    assert "resumed with other sources: step 0: aaa, sha256 1111111111111111, step 200: not a git checkout, sha256 2222" in text
