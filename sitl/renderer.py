"""Headless OpenGL rendering of a world (moderngl, EGL; Mesa's llvmpipe without a GPU).

One shared standalone context per process. Per frame: a sky pass, then each material's static
batch and each moving obstacle at its offset for time t; colour (RGB8) and, on request,
metric depth along the optical axis (R32F) are read back. The same world, pose and time give
the same pixels.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sitl.frames import projection_matrix_gl, view_matrix_gl
from sitl.mesh import FLOATS_PER_VERTEX, build_mesh
from sitl.textures import make_texture
from sitl.world import World
from vision.errors import BeesightError
from vision.types import CameraIntrinsics

INSTALL_HINT = (
    "headless OpenGL needs EGL and Mesa: on Debian/Ubuntu "
    "'apt-get install libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri libgbm1' "
    "(bash .ci/install does this)"
)

_VERTEX = """
#version 330
uniform mat4 u_view;
uniform mat4 u_proj;
uniform vec3 u_offset;
in vec3 in_pos;
in vec3 in_normal;
in vec2 in_uv;
out vec2 v_uv;
out vec3 v_normal;
out float v_depth;
void main() {
    vec4 eye = u_view * vec4(in_pos + u_offset, 1.0);
    v_depth = -eye.z;
    v_uv = in_uv;
    v_normal = in_normal;
    gl_Position = u_proj * eye;
}
"""

_FRAGMENT = """
#version 330
uniform sampler2D u_tex;
uniform float u_ambient;
uniform float u_directional;
uniform vec3 u_light_dir;
in vec2 v_uv;
in vec3 v_normal;
in float v_depth;
layout(location = 0) out vec4 f_color;
layout(location = 1) out float f_depth;
void main() {
    float lambert = max(dot(normalize(v_normal), -u_light_dir), 0.0);
    vec3 rgb = texture(u_tex, v_uv).rgb * (u_ambient + u_directional * lambert);
    f_color = vec4(min(rgb.bgr, vec3(1.0)), 1.0);  // BGR, as OpenCV wants
    f_depth = v_depth;
}
"""

_SKY_VERTEX = """
#version 330
in vec2 in_xy;
void main() { gl_Position = vec4(in_xy, 1.0, 1.0); }
"""

_SKY_FRAGMENT = """
#version 330
uniform vec3 u_sky;
layout(location = 0) out vec4 f_color;
layout(location = 1) out float f_depth;
void main() { f_color = vec4(u_sky.bgr, 1.0); f_depth = 0.0; }
"""


class RendererError(BeesightError):
    """OpenGL is unavailable or failed."""


_CONTEXT = None


def shared_context(llvmpipe_threads: int = 0):
    """The process's headless GL context (created on first use).

    ``llvmpipe_threads``: Mesa's software rasteriser threads (LP_NUM_THREADS) unless the user
    set that variable; 0 rasterises on the calling thread, which is fastest for a 320x200
    frame here and leaves the other cores to parallel flights.
    """
    global _CONTEXT
    if _CONTEXT is None:
        os.environ.setdefault("LP_NUM_THREADS", str(llvmpipe_threads))
        try:
            import moderngl

            _CONTEXT = moderngl.create_standalone_context(
                backend="egl", libegl="libEGL.so.1", libgl="libGL.so.1"
            )
        except Exception as exc:  # glcontext raises bare Exceptions with loader messages
            raise RendererError(
                f"cannot create an OpenGL context ({exc}); {INSTALL_HINT}"
            ) from None
    return _CONTEXT


@dataclass(frozen=True, eq=False)
class Rendered:
    """``bgr``: (H, W, 3) uint8; ``depth_m``: (H, W) float32 distance along the optical axis
    (inf where only sky is seen), or None when not requested."""

    bgr: np.ndarray
    depth_m: np.ndarray | None


class Renderer:
    """Renders one world through one camera. ``near_m``/``far_m`` clip the view."""

    def __init__(
        self,
        world: World,
        intrinsics: CameraIntrinsics,
        near_m: float = 0.05,
        far_m: float = 300.0,
        anisotropy: float = 1.0,
        llvmpipe_threads: int = 0,
    ) -> None:
        import moderngl

        self.world = world
        self.intrinsics = intrinsics
        ctx = self.ctx = shared_context(llvmpipe_threads)
        w, h = intrinsics.width_px, intrinsics.height_px
        self._size = (w, h)
        self._prog = ctx.program(vertex_shader=_VERTEX, fragment_shader=_FRAGMENT)
        self._sky_prog = ctx.program(vertex_shader=_SKY_VERTEX, fragment_shader=_SKY_FRAGMENT)
        self._sky_vao = ctx.vertex_array(
            self._sky_prog,
            [(ctx.buffer(np.array([-1, -1, 3, -1, -1, 3], np.float32).tobytes()), "2f", "in_xy")],
        )
        self._color = ctx.texture((w, h), 3, dtype="f1")
        self._depth_tex = ctx.texture((w, h), 1, dtype="f4")
        self._zbuf = ctx.depth_renderbuffer((w, h))
        self._fbo = ctx.framebuffer([self._color, self._depth_tex], self._zbuf)
        # rendered upside down, so that OpenGL's bottom-up read-back is top row first
        self._proj = np.diag([1.0, -1.0, 1.0, 1.0]) @ projection_matrix_gl(
            intrinsics.fx_px,
            intrinsics.fy_px,
            intrinsics.cx_px,
            intrinsics.cy_px,
            w,
            h,
            near_m,
            far_m,
        )
        self._textures = {}
        for name, mat in world.materials.items():
            img = make_texture(
                mat.texture, mat.color_rgb, mat.seed, Path(mat.file) if mat.file else None
            )
            tex = ctx.texture((img.shape[1], img.shape[0]), 3, np.ascontiguousarray(img).tobytes())
            tex.build_mipmaps()
            tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
            tex.anisotropy = anisotropy  # 8x costs ~3 ms per frame on llvmpipe
            tex.repeat_x = tex.repeat_y = True
            self._textures[name] = tex
        mesh = build_mesh(world)
        self.triangle_count = mesh.triangle_count
        self._static = [(name, self._vao(v)) for name, v in mesh.static_by_material.items()]
        self._moving = [(m.obstacle, m.material, self._vao(m.vertices)) for m in mesh.moving]
        light = np.asarray(world.lighting.direction_ned, np.float64)
        self._prog["u_light_dir"].value = tuple(light / np.linalg.norm(light))
        self._prog["u_ambient"].value = world.lighting.ambient
        self._prog["u_directional"].value = world.lighting.directional
        self._prog["u_proj"].write(self._proj.T.astype("f4").tobytes())
        self._sky_prog["u_sky"].value = tuple(c / 255.0 for c in world.lighting.sky_rgb)
        self._bgr = np.empty((h, w, 3), np.uint8)
        self._depth = np.empty((h, w), np.float32)

    def _vao(self, vertices: np.ndarray):
        assert vertices.shape[1] == FLOATS_PER_VERTEX
        buf = self.ctx.buffer(np.ascontiguousarray(vertices, np.float32).tobytes())
        return self.ctx.vertex_array(
            self._prog, [(buf, "3f 3f 2f", "in_pos", "in_normal", "in_uv")]
        )

    def render(
        self, position_ned_m, r_world_from_body: np.ndarray, t_s: float = 0.0, depth: bool = False
    ) -> Rendered:
        """The camera's view from the body pose at time ``t_s``."""
        import moderngl

        ctx = self.ctx
        self._fbo.use()
        ctx.disable(moderngl.CULL_FACE)
        ctx.disable(moderngl.DEPTH_TEST)
        self._fbo.clear(0.0, 0.0, 0.0, 1.0, depth=1.0)
        self._sky_vao.render(moderngl.TRIANGLES)
        ctx.enable(moderngl.DEPTH_TEST)
        view = view_matrix_gl(np.asarray(position_ned_m, np.float64), r_world_from_body)
        self._prog["u_view"].write(view.T.astype("f4").tobytes())
        self._prog["u_offset"].value = (0.0, 0.0, 0.0)
        for name, vao in self._static:
            self._textures[name].use(0)
            vao.render(moderngl.TRIANGLES)
        for obstacle, name, vao in self._moving:
            n, e = obstacle.center_at(t_s)
            self._prog["u_offset"].value = (
                n - obstacle.center_ne_m[0],
                e - obstacle.center_ne_m[1],
                0.0,
            )
            self._textures[name].use(0)
            vao.render(moderngl.TRIANGLES)
        self._fbo.read_into(self._bgr, components=3, attachment=0)
        depth_m = None
        if depth:
            self._fbo.read_into(self._depth, components=1, attachment=1, dtype="f4")
            depth_m = self._depth.copy()
            depth_m[depth_m <= 0.0] = math.inf
        return Rendered(self._bgr.copy(), depth_m)

    def release(self) -> None:
        for _, vao in self._static:
            vao.release()
        for *_, vao in self._moving:
            vao.release()
        for tex in self._textures.values():
            tex.release()
        for obj in (
            self._fbo,
            self._color,
            self._depth_tex,
            self._zbuf,
            self._sky_vao,
            self._prog,
            self._sky_prog,
        ):
            obj.release()
