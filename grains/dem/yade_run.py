"""Running a Yade batch script as a checked subprocess and reading its results back."""

from __future__ import annotations

import json
import logging
import os
import re
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np

from shapeclone.errors import SimulationError

SCRIPTS = Path(__file__).resolve().parent / "yade_scripts"
PROGRESS_EVERY_S = 5.0  # how often a running scene's progress.log is relayed to the log
logger = logging.getLogger(__name__)
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
#: Yade log lines that mean the scene is broken even though Yade carries on
_FATAL_PATTERNS = ("ERROR",)
#: LevelSet ray-tracing notes: a non-convex grain gives a few nodes more or fewer than asked for
#: (a ray crossing the surface several times, or missing a concavity). The Yade script itself
#: fails a body with fewer than 90 % of the asked nodes, so these are recorded, not fatal.
_RECORDED_PATTERNS = ("did not create a boundary node", "boundary nodes instead of")


def relay_progress(workdir: Path, done: int) -> int:
    """Log the lines the Yade script added to WORKDIR/progress.log past byte ``done`` (one per
    health check: phase, pressure or strain), so a long run shows on the terminal; returns the new offset."""
    path = Path(workdir) / "progress.log"
    try:
        with open(path, "rb") as fh:
            fh.seek(done)
            chunk = fh.read()
    except OSError:
        return done
    complete = chunk[: chunk.rfind(b"\n") + 1]
    for line in complete.decode(errors="replace").splitlines():
        if line.strip():
            logger.info("yade %s: %s", Path(workdir).name, line.strip())
    return done + len(complete)


def yade_executable() -> str:
    exe = shutil.which("yade")
    if exe is None:
        raise SimulationError(
            "the Yade DEM engine is not on PATH: install it (apt-get install yade) to run yade_triaxial", phase="setup"
        )
    return exe


def check_log(log: str, allowed_warnings: tuple[str, ...] = ()) -> list[str]:
    """Return the WARNING lines that are allowed; raise SimulationError for ERROR lines and for
    warnings that are neither allowed nor benign."""
    clean = _ANSI.sub("", log)
    warnings, fatal = [], []
    for line in clean.splitlines():
        if any(p in line for p in _FATAL_PATTERNS):
            fatal.append(line.strip())
        elif any(p in line for p in _RECORDED_PATTERNS):
            warnings.append(line.strip())
        elif "WARNING" in line or "WARN " in line:
            if any(a in line for a in allowed_warnings):
                warnings.append(line.strip())
            else:
                fatal.append(line.strip())
    if fatal:
        shown = "\n  ".join(fatal[:5]) + (f"\n  ... and {len(fatal) - 5} more" if len(fatal) > 5 else "")
        raise SimulationError(
            f"Yade logged {len(fatal)} ERROR or unexpected WARNING line(s) (pass allowed_warnings to accept a benign one):\n  {shown}",
            phase="setup",
        )
    return warnings


def run_yade_scene(
    workdir: Path,
    timeout_s: float,
    allowed_warnings: tuple[str, ...] = (),
    niceness: int = 0,
    script: str = "triaxial_scene.py",
    threads: int = 1,
) -> tuple[dict, dict[str, np.ndarray], str]:
    """Run ``yade -jTHREADS -n -x SCRIPT WORKDIR`` and return (result.json, series.npz arrays, log).

    Raises SimulationError naming the phase and step the script reported, for a non-zero exit,
    a missing result, or fatal log lines.
    """
    exe = yade_executable()
    cmd = [exe, f"-j{int(threads)}", "-n", "-x", str(SCRIPTS / script), str(workdir)]
    if niceness:
        cmd = ["nice", "-n", str(int(niceness))] + cmd
    env = dict(os.environ, OMP_NUM_THREADS=str(int(threads)))
    proc = subprocess.Popen(cmd, cwd=workdir, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline, relayed = time.monotonic() + timeout_s, 0
    while True:
        try:
            stdout, stderr = proc.communicate(timeout=max(0.01, min(PROGRESS_EVERY_S, deadline - time.monotonic())))
            break
        except subprocess.TimeoutExpired:  # retrying communicate loses no output
            relayed = relay_progress(workdir, relayed)
            if time.monotonic() >= deadline:
                proc.kill()
                stdout, stderr = proc.communicate()
                (workdir / "yade.log").write_text(stdout + stderr)
                raise SimulationError(
                    f"Yade ran past the {timeout_s:.0f} s timeout in {workdir}; raise timeout_s or make the scene smaller",
                    phase="timeout",
                ) from None
    relay_progress(workdir, relayed)
    log = stdout + stderr
    (workdir / "yade.log").write_text(log)
    result_file = workdir / "result.json"
    result = json.loads(result_file.read_text()) if result_file.exists() else None
    if result is not None and result.get("status") == "failed":
        raise SimulationError(
            f"Yade {result['phase']} phase failed at step {result['step']}: {result['reason']} "
            f"(state saved in {result.get('state_file') or 'nothing'}; log {workdir / 'yade.log'})",
            phase=result["phase"],
            step=int(result["step"]),
            state_file=result.get("state_file") or None,
        )
    if proc.returncode != 0 or result is None:
        tail = "\n".join(_ANSI.sub("", log).splitlines()[-15:])
        raise SimulationError(
            f"Yade exited with code {proc.returncode} without a result in {workdir}; last log lines:\n{tail}", phase="yade"
        )
    check_log(log, allowed_warnings)
    with np.load(workdir / "series.npz") as z:
        series = {k: np.asarray(z[k]) for k in z.files}
    return result, series, log


def yade_levelset_properties(ls, workdir: Path, surface_nodes: int = 200, timeout_s: float = 120.0) -> dict:
    """Volume, principal inertia (unit density) and centroid of the Yade LevelSet body built from
    ``ls`` (a shapeclone LevelSet expressed in the grain's principal frame)."""
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    np.savez(
        workdir / "levelset.npz",
        values=np.asarray(ls.values, float),
        origin=np.asarray(ls.origin, float),
        spacing=float(ls.spacing),
        surface_nodes=int(surface_nodes),
    )
    result, _series, _log = run_yade_scene(workdir, timeout_s, script="levelset_props.py")
    return result
