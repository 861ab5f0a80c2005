"""Headless OpenGL rendering of a world (moderngl, EGL; Mesa's llvmpipe without a GPU).

One shared standalone context per process. Per frame: each material's static batch and each
moving obstacle at its offset for time t, then the sky where nothing was drawn (skipped when
the clear colour is the sky exactly); colour (RGB8) and, on request,
metric depth along the optical axis (R32F) are read back. The same world, pose and time give
the same pixels.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from beesight.config.errors import BeesightError
from beesight.sitl.render.mesh import FLOATS_PER_VERTEX, build_mesh
from beesight.sitl.render.textures import make_texture
from beesight.sitl.vehicle.frames import projection_matrix_gl, view_matrix_gl
from beesight.sitl.world.model import World
from beesight.vision.types import CameraIntrinsics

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
uniform float u_ambient;
uniform float u_directional;
uniform vec3 u_light_dir;
in vec3 in_pos;
in vec3 in_normal;
in vec2 in_uv;
out vec2 v_uv;
out float v_shade;
out float v_depth;
void main() {
    vec4 eye = u_view * vec4(in_pos + u_offset, 1.0);
    v_depth = -eye.z;
    v_uv = in_uv;
    // Lambert per vertex: the faces are flat (and cylinders finely enough faceted), so this
    // equals per-pixel shading and saves llvmpipe a normalize per fragment
    v_shade = u_ambient + u_directional * max(dot(normalize(in_normal), -u_light_dir), 0.0);
    gl_Position = u_proj * eye;
}
"""

# The sensor: exposure gain, then Gaussian noise (u_noise_std, 0-1 units) per pixel and
# channel, drawn from a PCG hash (Jarzynski & Olano, "Hash Functions for GPU Rendering",
# JCGT 2020) of the pixel and the frame's seed, with Box-Muller: a seed gives the same frame.
_SENSOR = """
uniform float u_gain;
uniform float u_noise_std;
uniform uint u_seed;
uint pcg(uint v) {
    uint state = v * 747796405u + 2891336453u;
    uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}
vec3 sensor(vec3 bgr) {
    vec3 c = bgr * u_gain;
    if (u_noise_std > 0.0) {
        uint h = pcg(uint(gl_FragCoord.x) + 65536u * uint(gl_FragCoord.y) + pcg(u_seed));
        uint h2 = pcg(h);
        uint h3 = pcg(h2);
        uint h4 = pcg(h3);
        const float to_unit = 1.0 / 4294967296.0;
        float r1 = sqrt(-2.0 * log((float(h) + 0.5) * to_unit));
        float r2 = sqrt(-2.0 * log((float(h3) + 0.5) * to_unit));
        float a1 = 6.283185307 * float(h2) * to_unit;
        float a2 = 6.283185307 * float(h4) * to_unit;
        c += u_noise_std * vec3(r1 * cos(a1), r1 * sin(a1), r2 * cos(a2));
    }
    return clamp(c, 0.0, 1.0);
}
"""

# one fragment shader, compiled twice: colour only (most frames need no depth, and a second
# render target costs llvmpipe ~15%) and colour + metric depth
_FRAGMENT = (
    _SENSOR
    + """
uniform sampler2D u_tex;
in vec2 v_uv;
in float v_shade;
layout(location = 0) out vec4 f_color;
#ifdef WITH_DEPTH
in float v_depth;
layout(location = 1) out float f_depth;
#endif
void main() {
    // BGR for OpenCV; the texel lit and saturated first, as a sensor's exposure sees it
    f_color = vec4(sensor(min(texture(u_tex, v_uv).bgr * v_shade, vec3(1.0))), 1.0);
#ifdef WITH_DEPTH
    f_depth = v_depth;
#endif
}
"""
)

_SKY_VERTEX = """
#version 330
in vec2 in_xy;
void main() { gl_Position = vec4(in_xy, 1.0, 1.0); }
"""

_SKY_FRAGMENT = (
    "#version 330\n"
    + _SENSOR
    + """
uniform vec3 u_sky;
layout(location = 0) out vec4 f_color;
layout(location = 1) out float f_depth;
void main() { f_color = vec4(sensor(u_sky.bgr), 1.0); f_depth = 0.0; }
"""
)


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


@dataclass(frozen=True)
class Sensor:
    """A frame's exposure gain, noise (grey levels) and noise seed (uint32)."""

    gain: float = 1.0
    noise_std_grey: float = 0.0
    seed: int = 0


EXACT = Sensor()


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
        # two programs over the same vertex buffers: colour only, and colour + depth
        self._progs = {
            False: ctx.program(vertex_shader=_VERTEX, fragment_shader="#version 330\n" + _FRAGMENT),
            True: ctx.program(
                vertex_shader=_VERTEX,
                fragment_shader="#version 330\n#define WITH_DEPTH\n" + _FRAGMENT,
            ),
        }
        self._sky_prog = ctx.program(vertex_shader=_SKY_VERTEX, fragment_shader=_SKY_FRAGMENT)
        self._sky_vao = ctx.vertex_array(
            self._sky_prog,
            [(ctx.buffer(np.array([-1, -1, 3, -1, -1, 3], np.float32).tobytes()), "2f", "in_xy")],
        )
        self._sky_bgr = tuple(c / 255.0 for c in reversed(world.lighting.sky_rgb))
        self._color = ctx.texture((w, h), 3, dtype="f1")
        self._depth_tex = ctx.texture((w, h), 1, dtype="f4")
        self._zbuf = ctx.depth_renderbuffer((w, h))
        self._fbos = {
            False: ctx.framebuffer([self._color], self._zbuf),
            True: ctx.framebuffer([self._color, self._depth_tex], self._zbuf),
        }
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
            # RGBA: llvmpipe fetches 4-byte texels ~25% faster than 3-byte ones (same colours)
            rgba = np.dstack([img, np.full(img.shape[:2] + (1,), 255, np.uint8)])
            tex = ctx.texture((img.shape[1], img.shape[0]), 4, np.ascontiguousarray(rgba).tobytes())
            tex.build_mipmaps()
            tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
            tex.anisotropy = anisotropy  # 8x costs ~3 ms per frame on llvmpipe
            tex.repeat_x = tex.repeat_y = True
            self._textures[name] = tex
        mesh = build_mesh(world)
        self.triangle_count = mesh.triangle_count
        static = [(name, self._buffer(v)) for name, v in mesh.static_by_material.items()]
        moving = [(m.obstacle, m.material, self._buffer(m.vertices)) for m in mesh.moving]
        self._buffers = [b for _, b in static] + [b for *_, b in moving]
        self._static = {d: [(n, self._vao(d, b)) for n, b in static] for d in (False, True)}
        self._moving = {d: [(o, n, self._vao(d, b)) for o, n, b in moving] for d in (False, True)}
        light = np.asarray(world.lighting.direction_ned, np.float64)
        for prog in self._progs.values():
            prog["u_light_dir"].value = tuple(light / np.linalg.norm(light))
            prog["u_ambient"].value = world.lighting.ambient
            prog["u_directional"].value = world.lighting.directional
            prog["u_proj"].write(self._proj.T.astype("f4").tobytes())
        self._sky_prog["u_sky"].value = tuple(c / 255.0 for c in world.lighting.sky_rgb)
        self._bgr = np.empty((h, w, 3), np.uint8)
        self._depth = np.empty((h, w), np.float32)

    def _buffer(self, vertices: np.ndarray):
        assert vertices.shape[1] == FLOATS_PER_VERTEX
        return self.ctx.buffer(np.ascontiguousarray(vertices, np.float32).tobytes())

    def _vao(self, depth: bool, buf):
        return self.ctx.vertex_array(
            self._progs[depth], [(buf, "3f 3f 2f", "in_pos", "in_normal", "in_uv")]
        )

    def render(
        self,
        position_ned_m,
        r_world_from_body: np.ndarray,
        t_s: float = 0.0,
        depth: bool = False,
        sensor: Sensor | None = None,
    ) -> Rendered:
        """The camera's view from the body pose at time ``t_s``, through ``sensor``'s gain
        and noise (None: the scene's exact colours)."""
        import moderngl

        ctx = self.ctx
        prog = self._progs[depth]
        fbo = self._fbos[depth]
        fbo.use()
        sensor = sensor or EXACT
        for p in (prog, self._sky_prog):
            p["u_gain"].value = sensor.gain
            p["u_noise_std"].value = sensor.noise_std_grey / 255.0
            p["u_seed"].value = sensor.seed
        fbo.clear(*self._sky_bgr, 1.0, depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"
        # back faces are culled (the mesh winds every triangle to its normal); the projection's
        # y flip turns counter-clockwise into clockwise on screen
        ctx.front_face = "cw"
        ctx.enable(moderngl.CULL_FACE)
        view = view_matrix_gl(np.asarray(position_ned_m, np.float64), r_world_from_body)
        prog["u_view"].write(view.T.astype("f4").tobytes())
        prog["u_offset"].value = (0.0, 0.0, 0.0)
        for name, vao in self._static[depth]:
            self._textures[name].use(0)
            vao.render(moderngl.TRIANGLES)
        for obstacle, name, vao in self._moving[depth]:
            n, e = obstacle.center_at(t_s)
            prog["u_offset"].value = (
                n - obstacle.center_ne_m[0],
                e - obstacle.center_ne_m[1],
                0.0,
            )
            self._textures[name].use(0)
            vao.render(moderngl.TRIANGLES)
        if depth or sensor != EXACT:
            # the sky last, at the far plane, so only what nothing covers is shaded: the
            # sensor's noise over the sky too, and depth 0 (= nothing seen) in the depth target
            ctx.disable(moderngl.CULL_FACE)
            ctx.depth_func = "<="
            self._sky_vao.render(moderngl.TRIANGLES)
        fbo.read_into(self._bgr, components=3, attachment=0)
        depth_m = None
        if depth:
            fbo.read_into(self._depth, components=1, attachment=1, dtype="f4")
            depth_m = self._depth.copy()
            depth_m[depth_m <= 0.0] = math.inf
        return Rendered(self._bgr.copy(), depth_m)

    def release(self) -> None:
        for d in (False, True):
            for _, vao in self._static[d]:
                vao.release()
            for *_, vao in self._moving[d]:
                vao.release()
        for obj in (*self._buffers, *self._textures.values(), *self._fbos.values()):
            obj.release()
        for obj in (
            self._color,
            self._depth_tex,
            self._zbuf,
            self._sky_vao,
            *self._progs.values(),
            self._sky_prog,
        ):
            obj.release()
