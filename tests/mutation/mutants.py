"""A curated mutation check: named bugs a wrong twin could have, each of which the fast test tier must catch.

Each mutation replaces one exact text in one file of a *copy* of the repository (the tracked files, copied to a
temporary folder; the real tree is never edited), then runs the fast tier there (``pytest -q -x -m "not slow"``,
or ``--quick``: only the tests listed with the mutation). A mutation is *killed* if the tests fail, *survived* if
they pass, *stale* if its text is no longer in the file (the list must then be updated: that is reported, not
hidden). The unmutated copy is run first; tests that already fail there are left out of every mutation's run and
listed under the table.

    python tests/mutation/mutants.py                 # every mutation, the whole fast tier (slow: ~1-2 min each)
    python tests/mutation/mutants.py --quick         # each against its own tests (a few minutes in all)
    python tests/mutation/mutants.py -k imu -k gyro  # a subset by name
    make mutants                                     # the first form

The result table (markdown) goes to stdout; ``--json PATH`` also writes it as JSON. Exit status 1 if any
mutation survived or is stale. Not part of ``make test`` or CI: it is slow by design.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Mutation:
    name: str
    file: str
    old: str
    new: str
    description: str
    quick_tests: tuple[str, ...] = field(default_factory=tuple)   # for --quick; default: the whole fast tier


MUTATIONS: tuple[Mutation, ...] = (
    Mutation("imu-site-10cm-sideways", "models/q6155e/gimbal.xml",
             '<site name="imu" pos="0.02 0 0.03"', '<site name="imu" pos="0.02 0.1 0.03"',
             "the MPU-6050 site moved 10 cm to the side of the camera module (wrong lever arm to the IMU)",
             ("tests/integration/test_imu_under_motion.py",)),
    Mutation("lever-arm-sign", "twin/plant/model.py",
             'mount = base.add("site", name="mount", pos=lever_flu,',
             'mount = base.add("site", name="mount", pos=[-x for x in lever_flu],',
             "the mast lever arm's sign flipped (camera under the deck instead of up the mast)",
             ("tests/integration/test_imu_under_motion.py",)),
    Mutation("wave-phases-half-circle", "scenarios/motion/boat.py",
             "eps = 2.0 * math.pi * rng.random(p.n_components)", "eps = math.pi * rng.random(p.n_components)",
             "the wave components' random phases drawn on [0, pi) instead of [0, 2 pi)",
             ("tests/unit/scenarios/test_sea.py",)),
    Mutation("cascade-no-gyro-bias-correction", "controllers/stacks/cascade.py",
             "return float(m[0]) - b[0], float(m[1]) - b[1], float(m[2]) - b[2]",
             "return float(m[0]), float(m[1]), float(m[2])",
             "the cascade's rate loop uses the raw gyro mean (start-up bias calibration ignored)",
             ("tests/unit/controllers/test_cascade_rate_loop.py", "tests/integration/test_cascade.py")),
    Mutation("ratio-band-widened", "twin/thesis/tilt_study.py",
             "RATIO_BAND = (0.9, 1.25)", "RATIO_BAND = (0.5, 2.0)",
             "the tilt study's 'no amplitude reduction' band widened so that any ratio passes",
             ("tests/unit/twin/test_tilt_criteria.py",)),
    Mutation("gyro-scale-1.1", "twin/loop/parts.py",
             "self.sensor.process(self.raw_t, self.raw[:, 0:3], self.raw[:, 3:6])",
             "self.sensor.process(self.raw_t, 1.1 * self.raw[:, 0:3], self.raw[:, 3:6])",
             "the gyro reads 10 % high (true rate x 1.1 before the MPU-6050 model)",
             ("tests/integration/test_imu_under_motion.py",)),
    Mutation("accel-scale-1.1", "twin/loop/parts.py",
             "self.sensor.process(self.raw_t, self.raw[:, 0:3], self.raw[:, 3:6])",
             "self.sensor.process(self.raw_t, self.raw[:, 0:3], 1.1 * self.raw[:, 3:6])",
             "the accelerometer reads 10 % high (specific force x 1.1)",
             ("tests/integration/test_imu_under_motion.py",)),
    Mutation("belt-ratio-10pct", "twin/plant/model.py",
             "belt.joint[1].coef = -ratio ", "belt.joint[1].coef = -1.1 * ratio ",
             "the belt's ratio in the model 10 % off the ratio the drive converts with"),
    Mutation("pid-beta-ignored", "controllers/loops/pid.py",
             "p = self._k * (self._beta * r - y)", "p = self._k * (r - y)",
             "the PID's set-point weight beta ignored in eq. 8.18",
             ("tests/unit/controllers/test_pid.py",)),
    Mutation("complementary-alpha", "controllers/estimation/fusion.py",
             "a = self.tau_s / (dt_s + self.tau_s)", "a = self.tau_s / (2 * dt_s + self.tau_s)",
             "the complementary filter's alpha mis-set (time constant tau/2 instead of tau, eq. 4.15)",
             ("tests/unit/controllers/test_complementary.py",)),
    Mutation("encoder-resolution-doubled", "twin/sensors/encoder.py",
             "counts_per_rev: int = 2 ** 14", "counts_per_rev: int = 2 ** 15",
             "the encoders' resolution doubled (15 instead of 14 bits)",
             ("tests/unit/twin/test_encoder.py",)),
    Mutation("ramp-jerk-1.1", "controllers/models/tmc4361a.py",
             "acc = (L.amax_rad_s2, L.bow1_rad_s3, L.bow2_rad_s3)",
             "acc = (L.amax_rad_s2, 1.1 * L.bow1_rad_s3, 1.1 * L.bow2_rad_s3)",
             "the TMC4361A ramp's accelerating bows (jerk) 10 % high",
             ("tests/unit/controllers/test_tmc4361a_ramp.py",)),
    # ---- beyond the list
    Mutation("gimbal-xml-belt-stiffness", "models/q6155e/gimbal.xml",
             '<fixed name="tilt_belt" class="belt" stiffness="8.0"', '<fixed name="tilt_belt" class="belt" stiffness="9.0"',
             "the stand-alone gimbal.xml drifts from the twin's defaults (tilt belt 9 instead of 8 N m/rad)",
             ("tests/unit/models/test_model_files.py",)),
    Mutation("belt-stiffness-default", "twin/plant/params.py",
             "tilt_belt_stiffness_nm_rad: float = 8.0", "tilt_belt_stiffness_nm_rad: float = 9.0",
             "the twin's tilt belt stiffer than its documented modes (and gimbal.xml) say",
             ("tests/unit/models/test_model_files.py",)),
    Mutation("stepper-stiffness", "twin/plant/params.py",
             "return self.holding_torque_nm * self.rotor_teeth", "return 1.1 * self.holding_torque_nm * self.rotor_teeth",
             "the stepper's small-angle stiffness 10 % off T_hold N_r",
             ("tests/unit/models/test_model_files.py",)),
    Mutation("optical-axis-column", "twin/loop/recorder.py",
             'T["optical_axis_ned"] = R_cam[:, :, 0]', 'T["optical_axis_ned"] = R_cam[:, :, 2]',
             "the recorded optical axis is the camera's down axis, not its forward axis",
             ("tests/integration/test_truth_recomputed.py",)),
    Mutation("image-motion-sin", "twin/evaluation/metrics.py",
             "return optics.focal_px(hfov_rad) * np.tan(ang)", "return optics.focal_px(hfov_rad) * np.sin(ang)",
             "image motion with sin instead of tan of the frame-to-frame angle",
             ("tests/integration/test_truth_recomputed.py", "tests/unit/twin/test_metrics.py")),
    Mutation("image-motion-fov-swapped", "twin/evaluation/metrics.py",
             'for name, hfov in (("wide", optics.hfov_wide_rad), ("tele", optics.hfov_tele_rad)):',
             'for name, hfov in (("wide", optics.hfov_tele_rad), ("tele", optics.hfov_wide_rad)):',
             "the wide and tele fields of view swapped in the image-motion metric",
             ("tests/integration/test_truth_recomputed.py", "tests/unit/twin/test_metrics.py")),
    Mutation("rate-loop-gain", "controllers/stacks/cascade.py",
             "u[i] = _clip(u[i] + g * (w_des[i] - w_meas[i]), lim)",
             "u[i] = _clip(u[i] + 1.1 * g * (w_des[i] - w_meas[i]), lim)",
             "the cascade's rate-loop gain 10 % above its setting",
             ("tests/unit/controllers/test_cascade_rate_loop.py",)),
    Mutation("stream-boundary-frame", "twin/evaluation/streaming.py",
             "        if self._im_axis is not None:",
             "        if False:",
             "a streamed run drops the frame pair across each segment boundary from the image motion",
             ("tests/integration/test_streaming.py",)),
    Mutation("imu-compiled-filter-order", "twin/sensors/imu_compiled.py",
             "ZI[f, n + 1, c] + x * B[f, n + 1] - y * A[f, n + 1]",
             "ZI[f, n + 1, c] + (x * B[f, n + 1] - y * A[f, n + 1])",
             "the compiled DLPF's sum re-associated (last-bit differences from scipy's lfilter)",
             ("tests/unit/twin/test_imu_compiled.py",)),
    Mutation("gyro-fit-tilt-sign", "controllers/calibration/gyro.py",
             "TILT_AXIS_SENSOR * (tilt1_rad - tilt0_rad)",
             "TILT_AXIS_SENSOR * (tilt0_rad - tilt1_rad)",
             "the sweep's tilt moves integrated with the wrong sign (the gyro's sensitivity fit)",
             ("tests/unit/controllers/test_self_calibration.py",)),
    Mutation("gyro-correction-drops-offset", "controllers/calibration/gyro.py",
             "return (g - self._b) @ self._minv.T + self._b",
             "return g @ self._minv.T",
             "the gyro's sensitivity correction applied to the offset too (the filter's bias no longer matches)",
             ("tests/unit/controllers/test_self_calibration.py",)),
    Mutation("settled-turn-during-run", "twin/faults/inject.py",
             "-(f.duration_s + 1.0) if f.settled else f.start_s",
             "0.0 if f.settled else f.start_s",
             "the fast turn's settled reference turns during the run instead of before it",
             ("tests/unit/twin/test_faults_catalogue.py",)),
)


def _tracked_files(root: Path) -> list[str]:
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=root,
                         check=True, capture_output=True).stdout.decode()
    return [p for p in out.split("\0") if p]


def make_copy(root: Path, dest: Path) -> None:
    """The working tree's tracked and untracked-but-not-ignored files (what the tests see), not .git."""
    for rel in _tracked_files(root):
        src = root / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)


_FAILED = re.compile(r"^(?:FAILED|ERROR) (\S+)", re.MULTILINE)
BASELINE_EXCLUDED: list[str] = []


def run_tests(copy: Path, tests: tuple[str, ...], timeout_s: float, exclude: tuple[str, ...] = (),
              stop_first: bool = True) -> tuple[int, str, float]:
    env = {**os.environ, "PYTHONPATH": str(copy), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "CI": "1"}
    cmd = [sys.executable, "-m", "pytest", "-q", "-m", "not slow", "-p", "no:cacheprovider", *exclude, *tests]
    if stop_first:
        cmd.insert(4, "-x")
    else:                                   # the baseline: see everything that fails, even a module that won't import
        cmd.insert(4, "--continue-on-collection-errors")
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, cwd=copy, env=env, capture_output=True, text=True, timeout=timeout_s)
        rc, out = p.returncode, p.stdout + p.stderr
    except subprocess.TimeoutExpired as e:
        rc, out = -1, f"timeout after {timeout_s:.0f} s\n{e.stdout or ''}"
    return rc, out, time.perf_counter() - t0


def baseline_exclusions(out: str) -> tuple[str, ...]:
    """pytest options that leave out what already fails unmutated: --ignore for a module that does not even
    collect, --deselect for a failing test. Reported with the result, never silent."""
    opts = []
    for nodeid in dict.fromkeys(_FAILED.findall(out)):
        opts.append(f"--deselect={nodeid}" if "::" in nodeid else f"--ignore={nodeid}")
    return tuple(opts)


def check(mutations, quick: bool, timeout_s: float, keep: bool = False) -> list[dict]:
    tmp = Path(tempfile.mkdtemp(prefix="ptz-mutants-"))
    copy = tmp / "repo"
    copy.mkdir()
    try:
        make_copy(ROOT, copy)
        own = quick and all(m.quick_tests for m in mutations)
        baseline = sorted({t for m in mutations for t in m.quick_tests}) if own else []
        rc, out, dt = run_tests(copy, tuple(baseline), timeout_s, stop_first=False)
        exclude = baseline_exclusions(out) if rc == 1 else ()
        if rc not in (0, 1) or (rc == 1 and not exclude):
            sys.stderr.write(out[-4000:])
            raise SystemExit(f"the unmutated copy's tests do not run (rc={rc}); fix that first")
        BASELINE_EXCLUDED[:] = exclude
        print(f"baseline: rc {rc} in {dt:.0f} s; excluded as already failing: {list(exclude) or 'none'}",
              file=sys.stderr)
        rows = []
        for m in mutations:
            path = copy / m.file
            text = path.read_text()
            n = text.count(m.old)
            row = {"name": m.name, "file": m.file, "description": m.description,
                   "tests": "own" if quick and m.quick_tests else "fast tier"}
            if n != 1:
                row.update(result="stale", by=f"text found {n} times", time_s=0.0)
                rows.append(row)
                print(f"{m.name}: stale", file=sys.stderr)
                continue
            path.write_text(text.replace(m.old, m.new))
            try:
                ignored = {o.split("=", 1)[1] for o in exclude if o.startswith("--ignore=")}
                tests = tuple(t for t in m.quick_tests if t not in ignored) if quick else ()
                if quick and m.quick_tests and not tests:
                    row.update(result="untested", by="its tests fail without the mutation", time_s=0.0)
                    rows.append(row)
                    continue
                rc, out, dt = run_tests(copy, tests, timeout_s, exclude)
            finally:
                path.write_text(text)
            failed = _FAILED.findall(out)
            if rc == 0:
                result, by = "survived", ""
            elif rc == 1:
                result, by = "killed", failed[0] if failed else "(failure)"
            elif rc == -1:
                result, by = "killed (timeout)", ""
            else:
                result, by = f"killed (pytest rc {rc})", failed[0] if failed else out.strip().splitlines()[-1][:120]
            row.update(result=result, by=by, time_s=round(dt, 1))
            rows.append(row)
            print(f"{m.name}: {result} {by} ({dt:.0f} s)", file=sys.stderr)
        return rows
    finally:
        if keep:
            print(f"copy kept in {copy}", file=sys.stderr)
        else:
            shutil.rmtree(tmp, ignore_errors=True)


def table(rows: list[dict]) -> str:
    lines = ["| mutation | file | killed? | by | time [s] |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| `{r['name']}`: {r['description']} | `{r['file']}` | {r['result']} | "
                     f"{('`' + r['by'] + '`') if r['by'] else ''} | {r['time_s']:.0f} |")
    killed = sum(r["result"].startswith("killed") for r in rows)
    lines.append(f"\n{killed} of {len(rows)} killed.")
    if BASELINE_EXCLUDED:
        lines.append("Left out because they fail without any mutation: "
                     + ", ".join(f"`{o.split('=', 1)[1]}`" for o in BASELINE_EXCLUDED) + ".")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="run each mutation against its listed tests only")
    ap.add_argument("-k", action="append", default=[], help="only mutations whose name contains this (repeatable)")
    ap.add_argument("--json", type=Path, help="also write the rows as JSON")
    ap.add_argument("--timeout", type=float, default=1200.0, help="per test run [s]")
    ap.add_argument("--keep", action="store_true", help="keep the temporary copy")
    ap.add_argument("--list", action="store_true", help="list the mutations and exit")
    a = ap.parse_args(argv)
    chosen = [m for m in MUTATIONS if not a.k or any(k in m.name for k in a.k)]
    if a.list:
        for m in chosen:
            print(f"{m.name:34s} {m.file:36s} {m.description}")
        return 0
    if not chosen:
        raise SystemExit(f"no mutation matches {a.k}")
    rows = check(chosen, a.quick, a.timeout, a.keep)
    print(table(rows))
    if a.json:
        a.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0 if all(r["result"].startswith("killed") for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
