"""Offscreen rendering of the front camera and a top-down view (headless: MUJOCO_GL=egl).

``mujoco.Renderer`` binds one GL context to one model; task scenes compile a
new model on every reset, so :class:`SceneRenderer` keeps a single GL context
for its lifetime and only rebuilds the (cheap) MuJoCo render context when the
model changes. Shadows, reflections and the skybox are off, which keeps a
224x224 frame of a primitive-geom scene in a few milliseconds on a CPU.
"""
from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
# Mesa's software rasteriser (llvmpipe) draws small frames faster in the calling thread than with
# its worker threads when the CPU is shared with physics: 224x224 took ~6.2 ms vs ~8.8 ms here
# (2 busy cores). Set LP_NUM_THREADS yourself to override; it must be set before GL starts.
os.environ.setdefault("LP_NUM_THREADS", "0")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

_OFF_FLAGS = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
              mujoco.mjtRndFlag.mjRND_SKYBOX)


def _gl_context_class():
    """EGL unless MUJOCO_GL names another backend (works even if mujoco was imported first)."""
    if os.environ.get("MUJOCO_GL", "egl").lower() == "egl":
        from mujoco.egl import GLContext  # the backend MUJOCO_GL names: EGL may be absent elsewhere
    else:
        from mujoco.gl_context import GLContext  # the backend MUJOCO_GL names (glfw, osmesa)
    return GLContext


class SceneRenderer:
    """Renders RGB pictures of whichever model it was last bound to."""

    def __init__(self, max_width: int = 640, max_height: int = 640, max_geom: int = 2000):
        self.max_width, self.max_height, self.max_geom = max_width, max_height, max_geom
        self._gl = _gl_context_class()(max_width, max_height)
        self._gl.make_current()
        self._model = None
        self._context = None
        self._scene = None
        self._option = mujoco.MjvOption()
        self._option.sitegroup[:] = 0  # sites (IMU, tray centre) are not part of the picture
        self._camera = mujoco.MjvCamera()

    def bind(self, model: mujoco.MjModel) -> None:
        """Use ``model`` from now on (uploads its textures; call again after changing them)."""
        self._gl.make_current()
        if model.vis.global_.offwidth < self.max_width or model.vis.global_.offheight < self.max_height:
            raise ValueError(f"model offscreen buffer {model.vis.global_.offwidth}x{model.vis.global_.offheight} "
                             f"is smaller than the renderer's {self.max_width}x{self.max_height}")
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._context)
        self._scene = mujoco.MjvScene(model, maxgeom=self.max_geom)
        for flag in _OFF_FLAGS:
            self._scene.flags[flag] = False
        self._model = model

    def _render(self, data: mujoco.MjData, width: int, height: int) -> np.ndarray:
        if self._model is None:
            raise RuntimeError("SceneRenderer.bind(model) was not called")
        if width > self.max_width or height > self.max_height:
            raise ValueError(f"{width}x{height} exceeds the renderer's {self.max_width}x{self.max_height}")
        self._gl.make_current()
        mujoco.mjv_updateScene(self._model, data, self._option, None, self._camera,
                               mujoco.mjtCatBit.mjCAT_ALL.value, self._scene)
        rect = mujoco.MjrRect(0, 0, width, height)
        mujoco.mjr_render(rect, self._scene, self._context)
        rgb = np.empty((height, width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(rgb, None, rect, self._context)
        return np.flipud(rgb)

    def render_camera(self, data: mujoco.MjData, camera_id: int, width: int, height: int) -> np.ndarray:
        """uint8 (height, width, 3) from a camera of the model."""
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = camera_id
        return self._render(data, width, height)

    def render_free(self, data: mujoco.MjData, lookat, distance_m: float, azimuth_deg: float,
                    elevation_deg: float, width: int, height: int) -> np.ndarray:
        """From a free camera ``distance_m`` from ``lookat``, looking along (azimuth, elevation)."""
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.lookat[:] = [float(v) for v in lookat]
        self._camera.distance, self._camera.azimuth, self._camera.elevation = distance_m, azimuth_deg, elevation_deg
        return self._render(data, width, height)

    def render_topdown(self, data: mujoco.MjData, centre_xy, span_m: float, width: int, height: int) -> np.ndarray:
        """An orthographic view straight down on ``centre_xy``: +x right, +y up, ``span_m`` tall.

        (MuJoCo's orthographic free camera takes its view height from ``vis.global_.fovy``,
        which is set for the call and restored.)
        """
        if self._model is None:
            raise RuntimeError("SceneRenderer.bind(model) was not called")
        saved = self._model.vis.global_.fovy
        self._camera.orthographic = 1
        self._model.vis.global_.fovy = span_m
        try:
            return self.render_free(data, (centre_xy[0], centre_xy[1], 0.0), 10.0, 90.0, -90.0, width, height)
        finally:
            self._model.vis.global_.fovy = saved
            self._camera.orthographic = 0

    def close(self) -> None:
        if self._gl is not None:
            self._context = None
            self._gl.free()
            self._gl = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
