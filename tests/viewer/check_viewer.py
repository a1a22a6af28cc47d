"""Manual check of the recording in rerun's web viewer (``make check-viewer``): the "3D twin" panel is not empty.

Run it when the recording or its blueprint changes (twin/outputs/recording.py). Steps: a short ``boat`` run writes
a recording; ``rerun FILE --serve-web`` serves it; headless Chromium (Debian package ``chromium``; WebGL/WebGPU on
the SwiftShader software renderer) opens the web viewer, waits until it has drawn, and saves a screenshot through
the DevTools protocol (``websockets``); then the 3D panel's region of the screenshot must show the gimbal and the
optical-axis arrows: pixels of their colours (recording.py ``_BODY_SHAPES``/``_RGB``), not just the grid and a
corner of a box. Exit 0 when it passes, 1 when the panel is empty, 2 when a tool is missing.

Not part of ``make test`` (it needs a browser and ~1 min); the automated proxy is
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
WIDTH, HEIGHT = 1600, 1000
# Colours the 3D panel must show (recording.py): the pan yoke, the camera module, the two optical-axis arrows.
MARKERS = {"pan yoke": (90, 140, 220), "actual axis": (250, 60, 40), "desired axis": (40, 200, 90)}
TOLERANCE = 40          # per channel: shading changes the lit colour
MIN_PIXELS = 150        # of all the marker colours together, in the 3D panel (an empty panel has ~0)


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


async def _screenshot(devtools_port: int, url: str, wait_s: float, out: Path) -> None:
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
        await call("Page.navigate", url=url)
        t_end = time.time() + wait_s
        while True:                              # the wasm viewer loads, fetches the recording and draws
            await asyncio.sleep(5.0)
            shot = await call("Page.captureScreenshot", format="png")
            out.write_bytes(base64.b64decode(shot["data"]))
            if sum(panel_marker_pixels(out).values()) >= MIN_PIXELS or time.time() > t_end:
                return


def panel_marker_pixels(png: Path) -> dict[str, int]:
    """Pixels of each marker colour in the 3D panel: the left 3/5 of the window (the blueprint's column_shares
    3:2) below the viewer's top bar and above its timeline."""
    from matplotlib.image import imread
    img = imread(png)[..., :3]
    img = (img * 255).astype(int) if img.dtype != np.uint8 else img.astype(int)
    h, w = img.shape[:2]
    panel = img[int(0.08 * h):int(0.80 * h), int(0.02 * w):int(0.58 * w)]
    return {name: int(np.count_nonzero(np.all(np.abs(panel - np.array(rgb)) <= TOLERANCE, axis=-1)))
            for name, rgb in MARKERS.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rrd", help="an existing recording (default: a fresh 12 s boat run)")
    ap.add_argument("--out", default="runs/check-viewer", help="folder for the run and the screenshot")
    ap.add_argument("--wait", type=float, default=180.0,
                    help="at most this many seconds for the viewer to load and draw (software rendering is slow)")
    a = ap.parse_args(argv)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    rerun = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if chromium is None:
        print("check-viewer: no chromium on PATH (Debian: apt-get install chromium)", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rrd = Path(a.rrd) if a.rrd else out / "recording.rrd"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL") or "egl"}
    if not a.rrd:
        subprocess.run([sys.executable, "-m", "twin.cli", "run", "boat", "--duration", "12", "--out", str(out),
                        "--quiet"], check=True, env=env, cwd=ROOT)
    web, grpc, devtools = _free_port(), _free_port(), _free_port()
    procs = []
    try:
        procs.append(subprocess.Popen([rerun, str(rrd.resolve()), "--serve-web", "--web-viewer-port", str(web),
                                       "--port", str(grpc)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      env={**env, "RERUN_ANALYTICS": "0"}))
        _wait_http(f"http://127.0.0.1:{web}/", 60)
        _wait_tcp(grpc, 60)
        time.sleep(3.0)                          # the server reads the file before it serves it
        profile = tempfile.mkdtemp(prefix="check-viewer-chromium-")
        procs.append(subprocess.Popen([chromium, "--headless=new", "--no-sandbox", "--use-angle=swiftshader",
                                       "--enable-unsafe-swiftshader", f"--remote-debugging-port={devtools}",
                                       f"--user-data-dir={profile}", f"--window-size={WIDTH},{HEIGHT}",
                                       "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        _wait_http(f"http://127.0.0.1:{devtools}/json/version", 30)
        url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        shot = out / "viewer.png"
        asyncio.run(_screenshot(devtools, url, a.wait, shot))
    finally:
        for p in reversed(procs):
            p.terminate()
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
    counts = panel_marker_pixels(shot)
    total = sum(counts.values())
    ok = total >= MIN_PIXELS
    print(f"check-viewer: {shot}: 3D panel marker pixels {counts} (total {total}, need >= {MIN_PIXELS}): "
          f"{'ok' if ok else 'EMPTY 3D PANEL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
