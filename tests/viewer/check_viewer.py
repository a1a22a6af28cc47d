"""Manual check of the recording in rerun's web viewer (``make check-viewer``): the "3D twin" panel is not empty.

Run it when the recording or its blueprint changes (twin/outputs/recording.py); docs/viewer.md says what a pass
looks like. Steps: a short ``boat`` run writes a recording; ``rerun FILE --serve-web`` serves it; headless Chromium
(Debian package ``chromium``; WebGL on the SwiftShader software renderer) opens the web viewer; screenshots are
taken through the DevTools protocol (``websockets``) every few seconds until two in a row are identical (the viewer
has loaded the whole recording and stopped drawing); then the 3D panel's region of that screenshot must show the
gimbal and the optical-axis arrows: pixels of the colours recording.py gives the camera module
(``_BODY_SHAPES["tilt"]``) and the arrows (``_RGB["actual"]``, ``_RGB["desired"]``), not just the grid and a corner
of the deck.

Then the negative control: the same recording served with a blueprint file (.rbl) whose 3D view is framed on the
deck (the world origin) instead of the camera and does not follow it -- the framing before issue 14 was fixed. The
same assertion must call that panel empty, or the check cannot tell a framed view from an empty one.

Exit 0 when the recording passes and the control fails, 1 otherwise, 2 when a tool is missing.
Not part of ``make test`` (it needs a browser and ~1-2 min); the automated stand-in is
tests/integration/test_cli_ux.py::test_the_3d_view_is_framed_on_the_camera_and_follows_it.
"""
from __future__ import annotations

import argparse
import asyncio
import base64
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from twin.outputs import recording  # noqa: E402  (after the sys.path line: the script runs from tests/viewer)

WIDTH, HEIGHT = 1600, 1000
#: The colours of what the 3D panel must show, from recording.py (not copied: they change together).
MARKERS = {"camera module": recording._BODY_SHAPES["tilt"][2], "pan yoke": recording._BODY_SHAPES["pan"][2],
           "actual axis": recording._RGB["actual"], "desired axis": recording._RGB["desired"]}
TOLERANCE = 40          # per channel: the viewer's shading changes the lit colour
#: What must be in view, as (marker names, at least this many pixels of them together in the 3D panel). A framed
#: panel on the 1600 x 1000 window has ~3300 camera-module and ~570 arrow pixels (docs/viewer.md); the control
#: (the deck in view, the gimbal out of it) has 0 arrow pixels. The yoke is not required: it sits mostly inside the
#: chassis cylinder and shows only its corners (~7 px).
REQUIRED = {"the gimbal (camera module)": (("camera module",), 500),
            "the optical-axis arrows": (("actual axis", "desired axis"), 150)}
SETTLE_PERIOD_S = 5.0   # between screenshots
SETTLED_CHANGED_FRACTION = 1e-4   # two screenshots differing in fewer pixels than this are "the same"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_tcp(port: int, timeout_s: float) -> None:
    t_end = time.time() + timeout_s
    while time.time() < t_end:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=2).close()
            return
        except OSError:
            time.sleep(0.3)
    raise SystemExit(f"check-viewer: port {port} did not open within {timeout_s:g} s")


def _wait_http(url: str, timeout_s: float) -> None:
    t_end = time.time() + timeout_s
    while time.time() < t_end:
        try:
            urllib.request.urlopen(url, timeout=2).read(1)
            return
        except OSError:
            time.sleep(0.3)
    raise SystemExit(f"check-viewer: {url} did not answer within {timeout_s:g} s")


def _read_rgb(png: Path) -> np.ndarray:
    from matplotlib.image import imread
    img = imread(png)[..., :3]
    return (img * 255).round().astype(int) if img.dtype != np.uint8 else img.astype(int)


def _changed_fraction(a: np.ndarray, b: np.ndarray) -> float:
    if a.shape != b.shape:
        return 1.0
    return float(np.count_nonzero(np.any(a != b, axis=-1))) / (a.shape[0] * a.shape[1])


async def _settled_screenshot(devtools_port: int, url: str, wait_s: float, out: Path) -> tuple[bool, float]:
    """Screenshots every SETTLE_PERIOD_S into `out` until two in a row are the same or wait_s has passed.
    Returns (settled, seconds from navigation to the last screenshot)."""
    import websockets
    targets = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{devtools_port}/json/list", timeout=10).read())
    page = next(t for t in targets if t.get("type") == "page")
    async with websockets.connect(page["webSocketDebuggerUrl"], max_size=2**28) as ws:
        n = 0

        async def call(method, **params):
            nonlocal n
            n += 1
            await ws.send(json.dumps({"id": n, "method": method, "params": params}))
            while True:
                msg = json.loads(await ws.recv())
                if msg.get("id") == n:
                    if "error" in msg:
                        raise SystemExit(f"check-viewer: Chromium refused {method}: {msg['error']}")
                    return msg.get("result", {})
        await call("Page.enable")
        await call("Emulation.setDeviceMetricsOverride", width=WIDTH, height=HEIGHT, deviceScaleFactor=1, mobile=False)
        t0 = time.time()
        await call("Page.navigate", url=url)
        previous = None
        while True:                              # the wasm viewer loads, fetches the recording and draws
            await asyncio.sleep(SETTLE_PERIOD_S)
            shot = await call("Page.captureScreenshot", format="png")
            out.write_bytes(base64.b64decode(shot["data"]))
            img = _read_rgb(out)
            blank = bool(np.all(img == img[0, 0]))   # the page before the viewer's first frame
            if previous is not None and not blank and _changed_fraction(img, previous) < SETTLED_CHANGED_FRACTION:
                return True, time.time() - t0
            if time.time() - t0 > wait_s:
                return False, time.time() - t0
            previous = img


def panel_marker_pixels(png: Path) -> dict[str, int]:
    """Pixels of each marker colour in the 3D panel: the left 3/5 of the window (the blueprint's column_shares
    3:2) below the viewer's top bar and the panel's title, above the timeline (the default layout: no camera or
    video panel below the 3D view)."""
    img = _read_rgb(png)
    h, w = img.shape[:2]
    panel = img[int(0.08 * h):int(0.80 * h), int(0.02 * w):int(0.58 * w)]
    return {name: int(np.count_nonzero(np.all(np.abs(panel - np.array(rgb)) <= TOLERANCE, axis=-1)))
            for name, rgb in MARKERS.items()}


def verdict(counts: dict[str, int]) -> tuple[bool, list[str]]:
    """(every REQUIRED thing is in view, one line per thing: its pixels, the minimum and ok/MISSING)."""
    lines, ok = [], True
    for what, (names, minimum) in REQUIRED.items():
        got = sum(counts[n] for n in names)
        ok &= got >= minimum
        lines.append(f"{what}: {got} px (need >= {minimum}) {'ok' if got >= minimum else 'MISSING'}")
    return ok, lines


def control_blueprint(path: Path) -> Path:
    """Write the negative control's blueprint: recording.py's own layout, but the 3D view's eye at
    EYE_OFFSET_WORLD_M from the world origin (the deck), looking at it and following nothing -- the camera on its
    mast is out of the picture. Returns `path`."""
    import rerun.blueprint as rrb
    framed_on_camera = recording.eye_controls
    recording.eye_controls = lambda _cam: rrb.EyeControls3D(
        kind=rrb.Eye3DKind.Orbital, position=list(recording.EYE_OFFSET_WORLD_M), look_target=[0.0, 0.0, 0.0],
        eye_up=[0.0, 0.0, 1.0])
    try:
        bp = recording._blueprint(False)
    finally:
        recording.eye_controls = framed_on_camera
    bp.save("ptz-twin", str(path))              # the recording's application id (recording.write_recording)
    return path


def look(files: list[Path], shot: Path, rerun: str, chromium: str, wait_s: float, env: dict) -> tuple[bool, float]:
    """Serve `files` (an .rrd, optionally an .rbl) in rerun's web viewer, open it in headless Chromium and save the
    settled screenshot to `shot`."""
    web, grpc, devtools = _free_port(), _free_port(), _free_port()
    procs = []
    try:
        procs.append(subprocess.Popen([rerun, *[str(f.resolve()) for f in files], "--serve-web",
                                       "--web-viewer-port", str(web), "--port", str(grpc)],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      env={**env, "RERUN_ANALYTICS": "0"}))
        _wait_http(f"http://127.0.0.1:{web}/", 60)
        _wait_tcp(grpc, 60)
        time.sleep(3.0)                          # the server reads the files before it serves them
        profile = tempfile.mkdtemp(prefix="check-viewer-chromium-")
        procs.append(subprocess.Popen([chromium, "--headless=new", "--no-sandbox", "--use-angle=swiftshader",
                                       "--enable-unsafe-swiftshader", f"--remote-debugging-port={devtools}",
                                       f"--user-data-dir={profile}", f"--window-size={WIDTH},{HEIGHT}",
                                       "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        _wait_http(f"http://127.0.0.1:{devtools}/json/version", 30)
        url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        return asyncio.run(_settled_screenshot(devtools, url, wait_s, shot))
    finally:
        for p in reversed(procs):
            p.terminate()
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


def _report(label: str, shot: Path, settled: bool, t_s: float) -> bool:
    counts = panel_marker_pixels(shot)
    ok, lines = verdict(counts)
    state = f"settled after {t_s:.0f} s" if settled else f"NOT settled after {t_s:.0f} s (the last screenshot)"
    print(f"check-viewer: {label}: {shot} ({state}); marker pixels {counts}")
    for line in lines:
        print(f"check-viewer:   {line}")
    return ok


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rrd", help="an existing recording of the default layout (default: a fresh 12 s boat run)")
    ap.add_argument("--out", default="runs/check-viewer", help="folder for the run and the screenshots")
    ap.add_argument("--wait", type=float, default=180.0,
                    help="at most this many seconds for the viewer to load and draw (software rendering is slow)")
    ap.add_argument("--no-control", action="store_true",
                    help="skip the negative control (the deck-framed blueprint must fail the same assertion)")
    a = ap.parse_args(argv)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    rerun = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if chromium is None:
        print("check-viewer: no chromium on PATH (Debian: apt-get install chromium)", file=sys.stderr)
        return 2
    if not Path(rerun).is_file():
        print("check-viewer: no rerun on PATH or beside this Python (pip install rerun-sdk)", file=sys.stderr)
        return 2
    import importlib.util
    if importlib.util.find_spec("websockets") is None:
        print("check-viewer: the Python package websockets is missing (pip install websockets)", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rrd = Path(a.rrd) if a.rrd else out / "recording.rrd"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL") or "egl"}
    if not a.rrd:
        subprocess.run([sys.executable, "-m", "twin.cli", "run", "boat", "--duration", "12", "--out", str(out),
                        "--quiet"], check=True, env=env, cwd=ROOT, stdout=subprocess.DEVNULL)
    shot = out / "viewer.png"
    passed = _report("the recording", shot, *look([rrd], shot, rerun, chromium, a.wait, env))
    if not passed:
        print("check-viewer: FAIL: the 3D panel does not show the gimbal and the optical axes")
        return 1
    if a.no_control:
        print("check-viewer: PASS (negative control skipped)")
        return 0
    control_shot = out / "viewer-control.png"
    rbl = control_blueprint(out / "control.rbl")
    control_passed = _report("the control (3D view framed on the deck)", control_shot,
                             *look([rrd, rbl], control_shot, rerun, chromium, a.wait, env))
    if control_passed:
        print("check-viewer: FAIL: the control's deck-framed 3D panel passed too: the assertion cannot tell a framed "
              "panel from an empty one")
        return 1
    print("check-viewer: PASS: the 3D panel shows the gimbal and the optical axes; the deck-framed control does not")
    return 0


if __name__ == "__main__":
    sys.exit(main())
