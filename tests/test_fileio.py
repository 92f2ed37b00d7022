"""Issue 14's write faults: a failed write is an error with nothing left behind, outputs of
one command appear together, temp files are plainly ours, symlinks are written through.

Each test drives the real writers (STL, STEP, gmsh, meshio, PNG) and injects the fault at the
operating-system boundary (/dev/full, an empty gmsh write, SIGTERM), in-process where the
process boundary is not what is tested."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tpms_cad import cli

from tpms_cad.io import files as fileio
from tpms_cad.errors import ValidationError
from tpms_cad.io.files import atomic_output, atomic_path

PART_TAG = ".tpms-cad-part-"

SAMPLE = Path(__file__).resolve().parents[1] / "samples" / "gyroid_p70_cell.step"
STL = ["stl", "-t", "G", "--porosity", "0.7", "--resolution", "12", "-q"]


def _disk_full(monkeypatch):
    """Every temp file our writers open writes to /dev/full: ENOSPC as on a full disk."""
    real = os.fdopen
    monkeypatch.setattr(fileio.os, "fdopen", lambda fd, mode="r", *a, **k: (os.close(fd), real(
        os.open("/dev/full", os.O_WRONLY), mode, *a, **k))[1])


def test_disk_full_is_one_line_exit_1_and_nothing_left(tmp_path, monkeypatch, capsys):
    _disk_full(monkeypatch)
    out = tmp_path / "x.stl"
    assert cli.main([*STL, "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no space left" in err and "nothing written" in err
    assert list(tmp_path.iterdir()) == []


def test_a_failed_write_leaves_the_existing_output_as_it_was(tmp_path, monkeypatch, capsys):
    """The work is done and the write fails (disk full): yesterday's file is still there, whole."""
    out = tmp_path / "x.stl"
    out.write_text("yesterday's mesh")
    _disk_full(monkeypatch)
    assert cli.main([*STL, "-o", str(out)]) == 1
    assert "nothing written" in capsys.readouterr().err
    assert out.read_text() == "yesterday's mesh" and [p.name for p in tmp_path.iterdir()] == ["x.stl"]


def test_a_writer_that_reports_success_but_writes_nothing_is_caught(tmp_path):
    """gmsh on a full disk: no error, an empty file. The check before the rename refuses it."""
    target = tmp_path / "m.inp"
    with pytest.raises(ValidationError, match="empty file"):
        with atomic_path(target) as tmp:
            Path(tmp).write_bytes(b"")
    with pytest.raises(ValidationError, match="incomplete .msh"):
        with atomic_path(tmp_path / "m.msh") as tmp:
            Path(tmp).write_text("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Nodes\n12 34")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("suffix", [".inp", ".msh", ".vtu"])
def test_mesh_on_a_full_disk_fails_with_nothing_written(suffix, tmp_path, monkeypatch, capsys):
    """On 922faf6: exit 0, 'wrote ...' and a 0-byte file (.inp/.msh); a traceback (.vtu)."""
    import gmsh
    import meshio

    monkeypatch.setattr(gmsh, "write", lambda path: Path(path).write_bytes(b""))  # what gmsh does
    monkeypatch.setattr(meshio.Mesh, "write", lambda self, path, *a, **k: (_ for _ in ()).throw(
        OSError(28, "No space left on device")))
    out = tmp_path / f"m{suffix}"
    assert cli.main(["mesh", str(SAMPLE), "-o", str(out), "--size", "0.25", "--curvature", "0", "-q"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "nothing written" in err and "Traceback" not in err
    assert ("empty file" in err) if suffix != ".vtu" else ("no space left" in err)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("target", ["/proc/x.stl", "/sys/x.stl"])
def test_pseudo_file_systems_are_refused_before_the_work(target, capsys):
    """os.access says /proc is writable; on 922faf6 this failed only after the mesh was made."""
    t0 = time.perf_counter()
    assert cli.main([*STL, "-o", target]) == 2
    assert "cannot write" in capsys.readouterr().err and time.perf_counter() - t0 < 2


def test_calibrate_checks_its_outputs_before_the_work(capsys):
    t0 = time.perf_counter()
    assert cli.main(["calibrate", "--csv", "/proc/t.csv", "-q"]) == 2
    assert "cannot write '/proc/t.csv'" in capsys.readouterr().err and time.perf_counter() - t0 < 2


def test_temp_files_are_plainly_ours_and_stale_ones_are_cleaned(tmp_path):
    old = tmp_path / f".cell.step{PART_TAG}abc123.step"
    fresh = tmp_path / f".cell.step{PART_TAG}def456.step"
    foreign = tmp_path / ".cell.step.xyz.part"  # someone else's naming: never touched
    for p in (old, fresh, foreign):
        p.write_text("x")
    os.utime(old, (time.time() - 2 * 86400,) * 2)
    os.utime(foreign, (time.time() - 2 * 86400,) * 2)
    seen = []
    with atomic_output(tmp_path / "t.json", "w") as fh:
        seen = [p.name for p in tmp_path.iterdir() if p.name.startswith(".t.json")]
        fh.write("{}")
    assert len(seen) == 1 and PART_TAG in seen[0]
    assert not old.exists() and fresh.exists() and foreign.exists()
    assert fileio.clean_stale_parts(tmp_path, max_age=0) == 1 and not fresh.exists()


def test_sigterm_leaves_no_temp_file(tmp_path):
    """On 922faf6 SIGTERM during the write left .x.stl.XXXX.part behind."""
    script = (
        "import sys, time, tpms_cad.io.files as f\n"
        "from tpms_cad import cli\n"
        "real = f._finish\n"
        "def slow(tmp, target):\n"
        "    print('writing', flush=True); time.sleep(30); real(tmp, target)\n"
        "f._finish = slow\n"
        f"sys.exit(cli.main({[*STL, '-o', str(tmp_path / 'x.stl')]!r}))\n")
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == "writing"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 143 and "terminated; nothing written" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_staged_outputs_appear_all_or_none(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    with pytest.raises(KeyboardInterrupt):
        with fileio.staged_outputs():
            with atomic_output(a, "w") as fh:
                fh.write("{}")
            assert not a.exists()  # held back until the whole command is done
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
    with fileio.staged_outputs():
        for p in (a, b):
            with atomic_output(p, "w") as fh:
                fh.write("{}")
        assert fileio.staged_path(a) != str(a) and Path(fileio.staged_path(a)).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.json"]


def test_stl_and_preview_appear_together(tmp_path, monkeypatch, capsys):
    """An interrupt while the preview renders: on 922faf6 the STL was already in place while
    the message said 'nothing written'."""
    import tpms_cad.io.preview as preview

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(preview, "render_png", interrupted)
    out, png = tmp_path / "x.stl", tmp_path / "x.png"
    assert cli.main([*STL, "-o", str(out), "--preview", str(png)]) == 130
    assert "nothing written" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_symlinked_output_is_written_through_keeping_the_mode(tmp_path):
    target = tmp_path / "real.stl"
    target.write_text("old")
    target.chmod(0o600)
    link = tmp_path / "link.stl"
    link.symlink_to(target)
    assert cli.main([*STL, "-o", str(link)]) == 0
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.stat().st_size > 1000 and (target.stat().st_mode & 0o777) == 0o600
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.stl", "real.stl"]


def test_unitcell_outputs_appear_all_or_none(tmp_path, monkeypatch, capsys):
    """The issue's case: Ctrl-C while `unitcell --mesh x.inp --report r.json` meshes. On 922faf6
    x.step was already there while the message said 'nothing written'."""
    import tpms_cad.mesh.tets as femesh

    def interrupted(step, *a, **k):
        assert Path(step).exists() and not (tmp_path / "x.step").exists()  # gmsh reads the held-back STEP
        raise KeyboardInterrupt

    monkeypatch.setattr(femesh, "tet_mesh", interrupted)
    argv = ["unitcell", "-t", "P", "--porosity", "0.6", "--tolerance", "0.05", "-o", str(tmp_path / "x.step"),
            "--mesh", str(tmp_path / "x.inp"), "--report", str(tmp_path / "r.json"), "-q"]
    assert cli.main(argv) == 130
    assert "nothing written" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
