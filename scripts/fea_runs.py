"""Shared by the FEA scripts: run a `tpms-cad` command as a user would, time it, write docs.

Every case is a whole command in a fresh process (Python start-up, imports, the B-rep build
when there is one, meshing and solve), timed from start to exit; its peak memory is that
process's own maximum resident set (os.wait4). Run the scripts under `nice -n 10`: the
children inherit it.
"""

from __future__ import annotations

import json
import os
import platform
import shlex
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tpms_cad import __version__  # noqa: E402
from tpms_cad.io.files import atomic_output  # noqa: E402

CLI = [sys.executable, "-m", "tpms_cad.cli"]
TITLE = "Mathematical Modeling and Design of TPMS Porous Structures"


def run(args: list[str]) -> dict:
    """`tpms-cad ARGS --json --quiet` in a child process: its JSON, wall_s, peak_mb, command;
    on failure ok=False and the error line (a case that refuses to mesh is a result too)."""
    import tempfile

    cmd = CLI + args + ["--json", "--quiet"]
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, cwd=ROOT)
        _, status, usage = os.wait4(proc.pid, 0)  # this child's own peak RSS, not the children's max
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    row = {"command": "tpms-cad " + " ".join(shlex.quote(a) for a in args), "wall_s": wall,
           "peak_mb": usage.ru_maxrss / 1024, "returncode": proc.returncode, "ok": proc.returncode == 0}
    if proc.returncode == 0:
        row.update(json.loads(stdout))
    else:
        lines = stderr.strip().splitlines()
        row["error"] = lines[-1] if lines else f"exit {proc.returncode}"
    return row


def edges(row: dict) -> str:
    """How the quadratic tets' edges lie: curved on the geometry, or straight (fea's fallback
    when the curved ones fail SICN 0.1); linear tets are straight anyway."""
    if row.get("order") == 1:
        return "linear"
    return "straight" if row.get("straight_sided") else "curved"


def cost(row: dict) -> str:
    """The table's last two cells: the command's wall time (s) and peak memory (GB)."""
    return f"| {row['wall_s']:.0f} | {row['peak_mb'] / 1024:.2f} |"


def failed_row(head: str, row: dict, blanks: int) -> str:
    """A table row for a case that failed: its error, `blanks` empty cells, then its cost."""
    return head + f"| **failed**: {row['error']} " + "| " * blanks + cost(row)


def machine() -> dict:
    """What the numbers ran on, and how busy it was (another engineer shares the machine)."""
    mem_gb = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                text=True).stdout.strip()
    except OSError:
        commit = "?"
    return {"date": f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC", "version": __version__, "commit": commit,
            "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
            "memory_gib": round(mem_gb, 1), "python": platform.python_version(),
            "load_start": os.getloadavg()[0], "nice": os.nice(0)}


def provenance(script: str, argv: list[str], state: dict, seconds: float) -> list[str]:
    """The lines every generated page starts with: command, version, date, machine state."""
    cmd = f"nice -n {state['nice']} python scripts/{script} {' '.join(shlex.quote(a) for a in argv)}".rstrip()
    return [f"Made by `{cmd}` on {state['date']}, tpms-cad {state['version']} (commit {state['commit']}), "
            f"Python {state['python']}, {state['cores']} cores, {state['memory_gib']} GiB; "
            f"{seconds / 60:.0f} min in all. Machine shared with another job (load average "
            f"{state['load_start']:.1f} at the start, {os.getloadavg()[0]:.1f} at the end); one case at a time. "
            "Times and peak memory are whole commands (Python start-up included), each in its own process."]


def write(path: Path, text: str) -> None:
    """Atomically (a killed run leaves the old page, not half a new one)."""
    with atomic_output(path, "w") as fh:
        fh.write(text)


def save_png(fig, path: Path) -> None:
    with atomic_output(path, "wb") as fh:
        fig.savefig(fh, format="png")
