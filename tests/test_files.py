"""usarteam.files: output paths checked up front; writes whole or not at all."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from usarteam.files import (
    PNG,
    OutputPathError,
    Terminated,
    atomic_write,
    check_output_dir,
    check_output_path,
    save_figure,
    write_csv,
    write_json,
    write_text,
)


def test_check_output_path_refuses_bad_places(tmp_path: Path) -> None:
    afile = tmp_path / "a.json"
    afile.write_text("{}")
    cases = [
        ("", "empty path"),
        (str(tmp_path), "is a directory"),
        (str(tmp_path) + "/", "is a directory"),
        (str(afile / "x.json"), "is a file"),
        (str(tmp_path / "s.jpg"), "unsupported file type"),
        (str(tmp_path / ".png"), "unsupported file type"),
        ("/dev/null", "not a regular file"),
    ]
    for path, needle in cases:
        suffixes = PNG if path.endswith(("jpg", ".png")) else None
        with pytest.raises(OutputPathError, match=needle) as info:
            check_output_path(path, suffixes=suffixes, flag="--x")
        msg = str(info.value)
        assert "\n" not in msg and msg.startswith("--x"), msg
    assert check_output_path(tmp_path / "new" / "deeper" / "m.json") == (
        tmp_path / "new" / "deeper" / "m.json"
    )
    assert check_output_path(afile) == afile  # an existing file is replaced
    with pytest.raises(OutputPathError, match="not a folder"):
        check_output_dir(afile, flag="--out")
    assert check_output_dir(tmp_path / "out") == tmp_path / "out"


def test_control_characters_in_paths_are_escaped(tmp_path: Path) -> None:
    with pytest.raises(OutputPathError) as info:
        check_output_path(str(tmp_path / "a\x1b[31m\nb.jpg"), suffixes=PNG)
    assert str(info.value).isprintable()


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_unwritable_folder(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(OutputPathError, match="permission denied"):
            check_output_path(ro / "m.json")
    finally:
        ro.chmod(0o700)


def test_writes_replace_whole_and_leave_nothing_behind(tmp_path: Path) -> None:
    target = tmp_path / "m.json"
    write_json(target, {"a": 1})
    assert target.read_text() == '{\n  "a": 1\n}\n'
    with pytest.raises(RuntimeError), atomic_write(target, "w") as fh:
        fh.write("partial")
        raise RuntimeError("fails half-way")
    assert target.read_text() == '{\n  "a": 1\n}\n'
    with pytest.raises(ValueError):
        write_json(target, {"x": float("nan")})  # strict JSON: checked before writing
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json"]
    write_csv(tmp_path / "r.csv", [["a", "b"], [1, 2]])
    assert (tmp_path / "r.csv").read_bytes() == b"a,b\r\n1,2\r\n"


def test_usual_permissions(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        p = write_text(tmp_path / "new.txt", "x")
        assert stat.S_IMODE(p.stat().st_mode) == 0o644  # not mkstemp's 0600
        p.chmod(0o640)
        write_text(p, "y")
        assert stat.S_IMODE(p.stat().st_mode) == 0o640  # an existing file keeps its mode
    finally:
        os.umask(old)


def test_figure_must_be_png(tmp_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure()
    with pytest.raises(OutputPathError, match="PNG"):
        save_figure(fig, tmp_path / "s.jpg")
    p = save_figure(fig, tmp_path / "s.png")
    plt.close(fig)
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["s.png"]


_KILL_MID_WRITE = """
import os, signal, sys
signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal, also when the
# test runs from a shell's background job (which starts with SIGINT ignored)
from usarteam.files import atomic_write
with atomic_write(sys.argv[1], "wb") as fh:
    fh.write(b"new" * 1000)
    os.kill(os.getpid(), getattr(signal, sys.argv[2]))
    fh.write(b"never")
"""


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_signal_mid_write_keeps_the_old_file(tmp_path: Path, sig: str) -> None:
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    proc = subprocess.run(
        [sys.executable, "-c", _KILL_MID_WRITE, str(target), sig],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode != 0
    assert ("Terminated" if sig == "SIGTERM" else "KeyboardInterrupt") in proc.stderr
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]


def test_sigterm_handler_is_only_held_during_the_write(tmp_path: Path) -> None:
    assert issubclass(Terminated, KeyboardInterrupt)
    before = signal.getsignal(signal.SIGTERM)
    with atomic_write(tmp_path / "x.bin") as fh:
        fh.write(b"x")
        if before is signal.SIG_DFL:
            assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
    assert signal.getsignal(signal.SIGTERM) is before
