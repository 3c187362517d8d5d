"""Runs inside Blender (``blender -b --python blender_scene.py -- JOB.json``, or a Python with the
``bpy`` module: ``python blender_scene.py JOB.json``): renders the frames a job file lists.

Not imported by snowsim itself: it uses only ``bpy``, ``mathutils`` and the standard library, so
it runs in any Blender from 3.4 (Debian's) to 5.x.  The job (written by ``render_blender``):

    {"domain": [[x, y, z], [x, y, z]], "focus": [[x, y, z], [x, y, z]], "resolution": [w, h],
     "samples": n, "colour": "snow" | "temperature" | "liquid",
     "frames": [{"meshes": [{"path": "...ply", "kind": "snow" | "body"}], "png": "...png"}, ...]}

Meshes are PLY files with vertex colours (``red green blue``: the temperature map); a
``snow`` mesh gets the snow material (white, or its vertex colours with ``"temperature"``),
a ``body`` mesh a dark material (or its colours).  The camera looks at the centre of the
``focus`` box (what moves: the snow and the bodies over the frames) from the front right and
above (azimuth 35°, elevation 25°, as the default renderer) and frames its bounding sphere;
one sun and a sky-coloured world light the scene, over a ground plane at the domain's floor.  Each frame rendered
prints ``snowsim-frame K`` so the caller can show progress.
"""

import json
import math
import sys

import bpy
from mathutils import Vector


def _job_path():
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    return args[-1]


def _import_ply(path):
    if bpy.app.version >= (3, 6, 0):  # the C++ importer
        bpy.ops.wm.ply_import(filepath=path)
    else:  # the Python add-on of Blender 3.4 / 3.5
        bpy.ops.import_mesh.ply(filepath=path)
    return bpy.context.selected_objects[0]


def _material(name, colour, use_vertex_colours, roughness):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    bsdf = nodes.get("Principled BSDF")
    bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    if use_vertex_colours:
        attr = nodes.new("ShaderNodeAttribute")
        attr.attribute_name = "Col"
        links.new(attr.outputs["Color"], bsdf.inputs["Base Color"])
    return mat


def _setup(job):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = int(job["samples"])
    scene.cycles.use_denoising = bool(getattr(bpy.app.build_options, "openimagedenoise", False))
    scene.render.resolution_x, scene.render.resolution_y = job["resolution"]
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.film_transparent = False
    lo = Vector(job["domain"][0])
    flo, fhi = Vector(job["focus"][0]), Vector(job["focus"][1])
    centre, radius = (flo + fhi) / 2, max((fhi - flo).length / 2, 1e-3)
    az, el = math.radians(35.0), math.radians(25.0)
    toward = Vector((math.cos(el) * math.sin(az), -math.cos(el) * math.cos(az), math.sin(el)))
    cam_data = bpy.data.cameras.new("camera")
    cam_data.lens_unit = "FOV"
    cam_data.angle = math.radians(40.0)
    cam = bpy.data.objects.new("camera", cam_data)
    scene.collection.objects.link(cam)
    fit = radius / math.sin(cam_data.angle / 2)
    cam.location = centre + toward * fit
    cam.rotation_euler = (centre - cam.location).to_track_quat("-Z", "Y").to_euler()
    cam_data.clip_start, cam_data.clip_end = fit / 100, fit * 10
    scene.camera = cam
    sun_data = bpy.data.lights.new("sun", "SUN")
    sun_data.energy = 3.0
    sun_data.angle = math.radians(10.0)
    sun = bpy.data.objects.new("sun", sun_data)
    sun.rotation_euler = (math.radians(40.0), math.radians(10.0), math.radians(30.0))
    scene.collection.objects.link(sun)
    world = bpy.data.worlds.new("sky")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.55, 0.65, 0.8, 1.0)
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.7
    scene.world = world
    # a ground plane under the domain, so the snow has something to sit on
    bpy.ops.mesh.primitive_plane_add(size=1.0, location=(centre.x, centre.y, lo.z - 1e-4))
    ground = bpy.context.active_object
    ground.scale = (8 * radius, 8 * radius, 1.0)
    ground.data.materials.append(_material("ground", (0.25, 0.25, 0.27), False, 0.9))
    vertex = job["colour"] in ("temperature", "liquid")
    return scene, {"snow": _material("snow", (0.92, 0.94, 0.97), vertex, 0.55),
                   "body": _material("body", (0.35, 0.3, 0.28), vertex, 0.4)}


def main():
    with open(_job_path(), encoding="utf-8") as f:
        job = json.load(f)
    scene, materials = _setup(job)
    for k, frame in enumerate(job["frames"]):
        objects = []
        for m in frame["meshes"]:
            obj = _import_ply(m["path"])
            obj.data.materials.clear()
            obj.data.materials.append(materials[m["kind"]])
            if m["kind"] == "snow":  # the surface is smooth; bodies keep their facets
                for poly in obj.data.polygons:
                    poly.use_smooth = True
            objects.append(obj)
        scene.render.filepath = frame["png"]
        bpy.ops.render.render(write_still=True)
        for obj in objects:
            mesh = obj.data
            bpy.data.objects.remove(obj, do_unlink=True)
            bpy.data.meshes.remove(mesh)
        print(f"snowsim-frame {k}", flush=True)


main()
