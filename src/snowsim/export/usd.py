"""USD (Houdini Solaris, Blender, Omniverse, usdview) with Pixar's ``usd-core``: one ``run.usdc``.

Layout (Z up, metres, ``timeCodesPerSecond`` = ``framesPerSecond`` = the run's fps, so time
code = time [s] x fps; frame k of a run is time code k, the end state of a duration that is not
a multiple of 1/fps a fractional one):

- ``/World/Snow`` ``UsdGeom.Points``: the snow particles, time-sampled ``points``,
  ``velocities`` [m/s], constant ``widths`` (the spacing [m]) and the vertex primvars
  ``temperature`` [°C] and ``density`` [kg/m^3] (and ``liquid_fraction`` with melting);
- ``/World/Bodies/<name>`` ``UsdGeom.Xform`` with time-sampled ``xformOp:translate`` (centre
  of mass [m]) and ``xformOp:orient`` (quaternion), over a ``Mesh`` child of the same name in
  the body's frame: the body moves by its transform, its points are written once;
- ``/World/SnowSurface`` ``UsdGeom.Mesh`` (with surfaces): time-sampled points, topology,
  normals and the vertex primvar ``temperature``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np


class UsdWriter:
    """Builds the stage frame by frame; ``close`` saves it (atomically) to ``path``."""

    def __init__(self, path: Path, fps: float, spacing: float, bodies, surface: bool):
        from pxr import Sdf, Usd, UsdGeom, Vt

        self.path = Path(path)
        self._tmp = self.path.with_name(self.path.stem + ".tmp.usdc")
        self._tmp.unlink(missing_ok=True)
        self.stage = stage = Usd.Stage.CreateNew(str(self._tmp))
        self.fps = float(fps)
        stage.SetTimeCodesPerSecond(self.fps)
        stage.SetFramesPerSecond(self.fps)
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        world = UsdGeom.Xform.Define(stage, "/World")
        stage.SetDefaultPrim(world.GetPrim())
        self.snow = UsdGeom.Points.Define(stage, "/World/Snow")
        self.snow.CreateWidthsAttr(Vt.FloatArray([float(spacing)]))
        self.snow.SetWidthsInterpolation(UsdGeom.Tokens.constant)
        pv = UsdGeom.PrimvarsAPI(self.snow)
        self.temperature = pv.CreatePrimvar("temperature", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
        self.density = pv.CreatePrimvar("density", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
        self._pv = pv
        self.liquid = None  # the liquid_fraction primvar, made by the first frame that has w
        self.bodies = []
        UsdGeom.Scope.Define(stage, "/World/Bodies")
        from pxr import Tf

        for b in bodies:
            name = Tf.MakeValidIdentifier(b.name)
            while stage.GetPrimAtPath(f"/World/Bodies/{name}"):
                name += "_"
            xf = UsdGeom.Xform.Define(stage, f"/World/Bodies/{name}")
            translate = xf.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble)
            orient = xf.AddOrientOp(UsdGeom.XformOp.PrecisionDouble)
            mesh = UsdGeom.Mesh.Define(stage, f"/World/Bodies/{name}/{name}")  # Blender names the object so
            mesh.CreatePointsAttr(_vec3f(b.vertices))
            mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(b.faces)))
            mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(b.faces.ravel().tolist()))
            mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
            xf.GetPrim().SetCustomDataByKey("snowsim:body_name", b.name)
            self.bodies.append((translate, orient))
        self.surface = None
        if surface:
            self.surface = UsdGeom.Mesh.Define(stage, "/World/SnowSurface")
            self.surface.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
            self.surface_T = UsdGeom.PrimvarsAPI(self.surface).CreatePrimvar(
                "temperature", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
        self.first = self.last = None

    def frame(self, time: float, snow_x, snow_v, snow_T, snow_rho, body_X, body_q, surface=None, snow_w=None):
        """Time samples at ``time`` [s] (time code time x fps); snow_w: the liquid fraction (melting runs)."""
        from pxr import Gf, Sdf, UsdGeom, Vt

        tc = time * self.fps
        self.first = tc if self.first is None else min(self.first, tc)
        self.last = tc if self.last is None else max(self.last, tc)
        self.snow.GetPointsAttr().Set(_vec3f(snow_x), tc)
        self.snow.GetVelocitiesAttr().Set(_vec3f(snow_v), tc)
        self.temperature.Set(Vt.FloatArray.FromNumpy(np.ascontiguousarray(snow_T, dtype=np.float32)), tc)
        self.density.Set(Vt.FloatArray.FromNumpy(np.ascontiguousarray(snow_rho, dtype=np.float32)), tc)
        if snow_w is not None:
            if self.liquid is None:
                self.liquid = self._pv.CreatePrimvar("liquid_fraction", Sdf.ValueTypeNames.FloatArray,
                                                     UsdGeom.Tokens.vertex)
            self.liquid.Set(Vt.FloatArray.FromNumpy(np.ascontiguousarray(snow_w, dtype=np.float32)), tc)
        for (translate, orient), X, q in zip(self.bodies, body_X, body_q, strict=True):
            translate.Set(Gf.Vec3d(*map(float, X)), tc)
            orient.Set(Gf.Quatd(float(q[0]), Gf.Vec3d(float(q[1]), float(q[2]), float(q[3]))), tc)
        if self.surface is not None and surface is not None:
            s = self.surface
            s.GetPointsAttr().Set(_vec3f(surface.vertices), tc)
            s.GetFaceVertexCountsAttr().Set(Vt.IntArray.FromNumpy(np.full(len(surface.faces), 3, np.int32)), tc)
            s.GetFaceVertexIndicesAttr().Set(
                Vt.IntArray.FromNumpy(np.ascontiguousarray(surface.faces.ravel(), dtype=np.int32)), tc)
            s.GetNormalsAttr().Set(_vec3f(surface.normals), tc)
            s.SetNormalsInterpolation("vertex")
            self.surface_T.Set(Vt.FloatArray.FromNumpy(np.ascontiguousarray(surface.T, dtype=np.float32)), tc)

    def close(self) -> Path:
        if self.first is not None:
            self.stage.SetStartTimeCode(self.first)
            self.stage.SetEndTimeCode(self.last)
        self.stage.GetRootLayer().Save()
        del self.stage
        os.replace(self._tmp, self.path)
        return self.path


def _vec3f(a):
    from pxr import Vt

    return Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(a, dtype=np.float32).reshape(-1, 3))
