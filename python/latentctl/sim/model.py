"""The MuJoCo model of a robot from the same URDF as the core (`load_model`, used by the plant,
latentctl.sim.mujoco_sim.Simulation).

Facts this relies on (docs/design-walking.md#simulation-mujoco): the raw ANYmal URDFs do not load, because ANYmal B's
dummy base inertia and ANYmal C's camera and hatch inertias are not positive definite: each rejected tensor is
replaced by its diagonal. The floating base gets a free joint; inertias come from the URDF, never from
geometry (otherwise ANYmal C's base silently weighs 29 kg more). Contacts: elliptic cones with impratio 100
(pyramidal cones let standing feet creep), robot-floor pairs only (the thigh protectors overlap the base at
standing). MuJoCo orders joints as the URDF lists them; everything here maps by joint name to the core's
order.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Sequence

import numpy as np

import latentctl
from latentctl.sim.terrain import Terrain


def _sanitised_urdf(path, package_dirs: Sequence[str] = ()) -> str:
    """URDF text for MuJoCo: every non-positive-definite inertia replaced by its diagonal (see the module
    docstring), static links kept as bodies, visuals discarded, package:// mesh URIs resolved against
    `package_dirs` (MuJoCo reads Solo12's STL collision meshes itself) and COLLADA collision meshes left out
    (HyQ's trunk, hips and thighs: MuJoCo cannot read them; its shanks and feet are primitives)."""
    tree = ET.parse(path)
    for link in tree.getroot().iter("link"):  # MuJoCo decodes no COLLADA: HyQ's trunk and thigh meshes go
        for collision in link.findall("collision"):
            mesh = collision.find("geometry/mesh")
            if mesh is not None and mesh.get("filename", "").lower().endswith(".dae"):
                link.remove(collision)
    for mesh in tree.getroot().iter("mesh"):
        uri = mesh.get("filename", "")
        if uri.startswith("package://"):
            found = [f for f in (Path(d) / uri[len("package://"):] for d in package_dirs) if f.is_file()]
            if not found:
                raise ValueError(f"{Path(path).name}: mesh '{uri}' not found under the package directories "
                                 f"{list(package_dirs)}")
            mesh.set("filename", str(found[0]))
        elif uri and not Path(uri).is_absolute():  # relative to the URDF's folder, not the working directory
            mesh.set("filename", str(Path(path).parent / uri.removeprefix("file://")))
    for inertia in tree.getroot().iter("inertia"):
        keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        v = {k: float(inertia.get(k, 0.0)) for k in keys}
        inertia_matrix = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"], v["izz"]]])
        d = np.diag(inertia_matrix)
        ev = np.linalg.eigvalsh(inertia_matrix)  # MuJoCo checks positivity and the triangle inequality of these
        if not (np.all(ev > 0) and ev[0] + ev[1] >= ev[2]):
            for k in ("ixy", "ixz", "iyz"):
                inertia.set(k, "0")
            dd = np.maximum(d, 1e-9)
            # keep the principal moments physical (triangle inequality) when the diagonal alone is not
            if not (dd[0] + dd[1] >= dd[2] and dd[1] + dd[2] >= dd[0] and dd[0] + dd[2] >= dd[1]):
                dd[:] = dd.max()
            for k, val in zip(("ixx", "iyy", "izz"), dd):
                inertia.set(k, repr(float(val)))
    # Keep the feet (fixed-joint links) as bodies of their own, and drop the .dae visuals MuJoCo cannot read.
    extension = ET.Element("mujoco")
    ET.SubElement(extension, "compiler", fusestatic="false", discardvisual="true")
    tree.getroot().insert(0, extension)
    return ET.tostring(tree.getroot(), encoding="unicode")


def load_model(robot: latentctl.Robot, friction: float = 1.0, timestep: float = 1e-3, terrain: Terrain = Terrain()):
    """(mujoco.MjModel, joint qpos addresses (nq,), dof addresses (nq,)) in the core's joint order. The ground
    geoms are named 'floor' (and 'step')."""
    import mujoco

    spec = mujoco.MjSpec.from_string(_sanitised_urdf(robot.urdf_path, robot.package_dirs))
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.discardvisual = False  # the URDF visuals are gone already; keep the floor material below
    spec.option.timestep = timestep
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 100
    spec.body(robot.base_link).add_freejoint()
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = 1, 2  # robot geoms touch only the floor
        geom.friction = [friction, 0.005, 0.0001]
    floor = spec.worldbody.add_geom()
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [20, 20, 0.1]
    floor.contype, floor.conaffinity = 2, 1
    floor.friction = [friction, 0.005, 0.0001]
    floor.name = "floor"
    floor.quat = terrain.quaternion()
    if terrain.kind == "step":  # under the front feet, from halfway between the base and its front feet on
        feet = robot.foot_positions(robot.standing)
        edge = 0.5 * feet[[0, 2], 0].mean()  # the base origin starts at world x = 0
        box = spec.worldbody.add_geom()
        box.type, box.name = mujoco.mjtGeom.mjGEOM_BOX, "step"
        box.size = [10.0, 10.0, terrain.value / 2.0]
        box.pos = [edge + 10.0, 0.0, terrain.value / 2.0]
        box.contype, box.conaffinity = 2, 1
        box.friction = [friction, 0.005, 0.0001]
    # Appearance only (no effect on the physics): a checkered floor, so that motion shows in renderings,
    # a light following the robot, and the robot in a light grey.
    tex = spec.add_texture()
    tex.name, tex.type, tex.builtin = "grid", mujoco.mjtTexture.mjTEXTURE_2D, mujoco.mjtBuiltin.mjBUILTIN_CHECKER
    tex.rgb1, tex.rgb2, tex.width, tex.height = [0.25, 0.3, 0.35], [0.45, 0.5, 0.55], 256, 256
    mat = spec.add_material()
    mat.name, mat.texrepeat, mat.texuniform = "grid", [8, 8], True
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    floor.material = "grid"
    light = spec.worldbody.add_light()
    light.pos, light.dir, light.diffuse = [0, 0, 4], [0, 0, -1], [0.8, 0.8, 0.8]
    light.mode = mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
    for geom in spec.geoms:
        if geom.name == "step":  # (the checkered material is the floor's alone)
            geom.rgba = [0.55, 0.5, 0.45, 1.0]
        elif geom.name != "floor":
            geom.rgba = [0.75, 0.72, 0.68, 1.0]
    model = spec.compile()
    qadr, dadr = [], []
    for name in robot.joint_names:
        j = model.joint(name)
        qadr.append(int(j.qposadr[0]))
        dadr.append(int(j.dofadr[0]))
    return model, np.array(qadr), np.array(dadr)
