"""The camera module's own view: MuJoCo offscreen renders of the tele and wide lens (headless with MUJOCO_GL=egl).

The twin's physics model (twin/plant/model.py) is never rendered directly. A separate *render-only* model is built
from models/q6155e/scene.xml: its ``scenery`` body (sea to the horizon, sky, buoys and vessels at tele range, all
static visual geoms) plus a mocap ``rig`` carrying one camera per lens. Each frame the pose of the twin's ``view``
camera (the lens, models/q6155e/gimbal.xml) is copied onto the rig, the scene is built from the render model and
the twin's moving geoms (gimbal, deck, mast) are added to it. The physics model and its data are only read, so
rendering cannot change a run (bench/metrics_fingerprint.py, docs/video.md).

Lens geometry (pinhole, square pixels): the horizontal FOV is the lens' (66.7 deg wide ... 2.36 deg tele, [3P]
copies of the Q6155-E datasheet, docs/sources.md sec. 1.1), the vertical FOV follows from the render's aspect,
fovy = 2 atan(tan(HFOV/2) H/W). A render W px wide has W/1920 of the 1080p sensor's pixel pitch.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

import models
from twin.plant.model import GIMBAL_PREFIX

# Horizontal field of view of the lens at its two ends of the zoom [rad]. Source: [3P] copies of the Q6155-E
# datasheet (docs/sources.md sec. 1.1); the same numbers as twin/evaluation/metrics.py CameraOptics, which the image
# check compares against (tests/integration/test_video.py).
HFOV_RAD = {"wide": math.radians(66.7), "tele": math.radians(2.36)}
# The render model's offscreen buffer (models/q6155e/scene.xml <global offwidth/offheight>): 1080p.
MAX_SIZE_PX = (1920, 1080)


class CameraFrames(tuple):
    """``(t_s (F,), tele frames uint8 (F, H, W, 3))`` as before, plus ``.views`` = {lens: frames} of every lens."""

    def __new__(cls, t_s: np.ndarray, views: dict[str, np.ndarray]):
        first = views.get("tele", next(iter(views.values())))
        self = super().__new__(cls, (t_s, first))
        self.t_s, self.views = t_s, dict(views)
        return self

    def __reduce__(self):                    # picklable (ray / multiprocessing batch runs)
        return (CameraFrames, (self.t_s, self.views))


def fovy_deg(hfov_rad: float, width_px: int, height_px: int) -> float:
    """MuJoCo's vertical field of view [deg] for a horizontal FOV at an aspect W x H (pinhole, square pixels)."""
    return math.degrees(2.0 * math.atan(math.tan(0.5 * hfov_rad) * height_px / width_px))


def _rig_pose(m, d, cam_id: int) -> tuple[np.ndarray, np.ndarray]:
    """World position and wxyz orientation of camera cam_id of model m, from its body's pose (read-only on d)."""
    body = int(m.cam_bodyid[cam_id])
    R_body = d.xmat[body].reshape(3, 3)
    pos = d.xpos[body] + R_body @ m.cam_pos[cam_id]
    q_body = np.empty(4)
    mujoco.mju_mat2Quat(q_body, d.xmat[body])
    q = np.empty(4)
    mujoco.mju_mulQuat(q, q_body, m.cam_quat[cam_id])
    return pos, q


class RenderWorld:
    """The render-only model: scene.xml's scenery and a mocap rig with one camera per lens (see module doc)."""

    def __init__(self, width_px: int, height_px: int, lenses: tuple[str, ...] = ("tele", "wide")):
        spec = mujoco.MjSpec.from_file(str(models.path("q6155e/scene.xml")))
        spec.delete(spec.body("bracket"))                 # the stand-alone gimbal: the twin's own is added per frame
        rig = spec.worldbody.add_body(name="rig", mocap=True)
        for lens in lenses:
            rig.add_camera(name=lens, fovy=fovy_deg(HFOV_RAD[lens], width_px, height_px))
        self.m = spec.compile()
        self.d = mujoco.MjData(self.m)
        self.lenses = lenses
        self.scenery_body = self.m.body("scenery").id
        self.sea_z0 = float(self.m.body_pos[self.scenery_body, 2])

    def align_sea(self, twin_m) -> None:
        """Put the scenery's sea level at the twin's own sea plane (geom ``sea``, twin/plant/model.py), if it has one."""
        try:
            gid = twin_m.geom("sea").id
        except KeyError:
            return
        self.m.body_pos[self.scenery_body, 2] = float(twin_m.geom_pos[gid, 2])

    def place(self, pos: np.ndarray, quat_wxyz: np.ndarray) -> None:
        self.d.mocap_pos[0], self.d.mocap_quat[0] = pos, quat_wxyz
        mujoco.mj_kinematics(self.m, self.d)
        mujoco.mj_camlight(self.m, self.d)


class CameraView:
    """Offscreen renders of the lenses at a fixed frame rate from the twin's ``view`` camera pose (~3 ms/frame/lens).

    ``maybe_render(m, d)`` is called at the twin's truth instants (every 5 ms); a frame is taken at the first
    instant at or after each multiple of 1/fps, so frame times fall on the 5 ms grid (their exact times are kept).
    ``close()`` returns :class:`CameraFrames`.
    """

    def __init__(self, m, size: tuple[int, int], fps: float, lenses: tuple[str, ...] = ("tele", "wide")):
        w, h = int(size[0]), int(size[1])
        if not (0 < fps <= 60) or not (16 <= w <= MAX_SIZE_PX[0] and 16 <= h <= MAX_SIZE_PX[1]):
            raise ValueError(f"camera view {fps!r} fps at {size!r} is not allowed; expected 0 < fps <= 60 and "
                             f"16..{MAX_SIZE_PX[0]} x 16..{MAX_SIZE_PX[1]} px")
        if not lenses or any(x not in HFOV_RAD for x in lenses):
            raise ValueError(f"camera lenses {lenses!r} are not allowed; expected a subset of {tuple(HFOV_RAD)}")
        self.world = RenderWorld(w, h, tuple(lenses))
        self.world.align_sea(m)
        self.renderer = mujoco.Renderer(self.world.m, height=h, width=w)
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self.opt, self.pert = mujoco.MjvOption(), mujoco.MjvPerturb()
        self.period, self.next_t = 1.0 / fps, 0.0
        self.cam_id = m.camera(GIMBAL_PREFIX + "view").id
        self.t: list[float] = []
        self.frames: dict[str, list[np.ndarray]] = {lens: [] for lens in lenses}

    def render_now(self, m, d) -> dict[str, np.ndarray]:
        """One frame per lens at the twin's current (forward-kinematics) state."""
        self.world.place(*_rig_pose(m, d, self.cam_id))
        out = {}
        scn = self.renderer.scene
        for lens in self.frames:
            self.renderer.update_scene(self.world.d, camera=lens)
            n0 = scn.ngeom
            mujoco.mjv_addGeoms(m, d, self.opt, self.pert, mujoco.mjtCatBit.mjCAT_DYNAMIC, scn)
            for i in range(n0, scn.ngeom):      # the twin's materials are not in the render model's context
                scn.geoms[i].matid = -1
            out[lens] = self.renderer.render().copy()
        return out

    def maybe_render(self, m, d) -> None:
        if d.time + 1e-9 < self.next_t:
            return
        for lens, frame in self.render_now(m, d).items():
            self.frames[lens].append(frame)
        self.t.append(float(d.time))
        self.next_t += self.period

    def close(self) -> CameraFrames:
        self.renderer.close()
        if not self.t:
            return CameraFrames(np.zeros(0), {lens: np.zeros((0, 1, 1, 3), np.uint8) for lens in self.frames})
        return CameraFrames(np.array(self.t), {lens: np.stack(f) for lens, f in self.frames.items()})
