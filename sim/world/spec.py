"""Build the scene's MuJoCo model with ``mujoco.MjSpec``: town, movers, quadrotor with gimbal camera.

Static geometry is merged into one mesh per material (cut into spatial
tiles with ``camera.cull``, so the camera draws only those it sees) and
every mesh samples one texture atlas. Movers (target, traffic, pedestrians) are mocap bodies; their
moving parts (limbs, propellers) are geoms of the same body whose local
poses :mod:`sim.world.model` animates. Each mover drags a soft shadow: a
mocap body whose mesh is switched per frame among precomputed outlines for
16 headings (``geom_dataid``), cast along the sun.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from scenes.config import SceneConfig
from sim.seeds import stream

from . import models, textures, town_mesh
from .layout import CAR_COLORS, Town, shadow_offset
from .meshes import MeshBuilder, rot_z, sky_dome
from .textures import ATLAS_CELLS, Atlas
from .tiles import split_into_tiles

GRAVITY = 9.81
VEHICLE_GROUP = 3  # the vehicle's own geoms; hidden from the onboard camera
CULLED_GROUP = 4  # tiles and movers outside the camera's view, while it builds its scene (never left set)
ROTOR_ANGLES_DEG = (45.0, 135.0, 225.0, 315.0)  # X configuration, from +x (forward)
ROTOR_YAW_SIGN = (-1.0, 1.0, -1.0, 1.0)  # reaction torque sign per unit thrust (CCW rotors push -z)
# The airframe's shapes in the body frame (x forward, z up), m; sim.world.strike samples the same ones.
BODY_HALF_M = (0.1, 0.07, 0.035)  # central body box, half extents
NOSE_HALF_M, NOSE_POS_M = (0.04, 0.05, 0.02), (0.08, 0.0, 0.04)  # camera nose box on top of the body
ARM_HALF_WIDTH_M, ARM_HALF_HEIGHT_M = 0.012, 0.01  # arm bar, from the centre to each rotor
PROP_RADIUS_M, PROP_HALF_THICK_M, PROP_Z_M = 0.12, 0.005, 0.035  # rotor disc swept by the blades, its height
GIMBAL_PAN_Z_M = -0.06  # pan link below the body origin (rigid mount; the compliant mount ends at the same point)
GIMBAL_PAN_RADIUS_M, GIMBAL_PAN_HALF_M = 0.025, 0.015  # pan link cylinder
GIMBAL_TILT_DZ_M = -0.05  # tilt link below the pan link
GIMBAL_TILT_HALF_M = (0.035, 0.03, 0.03)  # tilt link (camera) box, half extents
SHADOW_BINS = 16  # heading bins of a mover's precomputed shadow outline
SKY_RADIUS_M, SKY_BELOW_DEG = 450.0, 15.0  # sky dome radius (inside the far clip plane) and reach below the horizon
FOG_FLAG = "aerial_haze"  # numeric present in models whose colour cameras render distance fog
_SHIRTS = ((0.8, 0.2, 0.2), (0.2, 0.4, 0.8), (0.9, 0.8, 0.2), (0.3, 0.6, 0.3), (0.9, 0.9, 0.9), (0.2, 0.2, 0.2),
           (0.55, 0.3, 0.6))
_PANTS = ((0.15, 0.17, 0.3), (0.25, 0.25, 0.27), (0.45, 0.38, 0.28))
_MATERIALS = {  # name: (specular, shininess), all sampling the atlas
    "ground": (0.05, 0.1), "building": (0.12, 0.2), "vegetation": (0.04, 0.1), "props": (0.3, 0.4),
    "car": (0.55, 0.7), "person": (0.08, 0.1), "drone": (0.3, 0.5),
}


@dataclass
class Mover:
    """A mocap body that :mod:`sim.world.model` moves each frame."""

    body: str
    kind: str  # "car", "person" or "drone"
    shape: str  # key of its shadow outlines
    limbs: list[tuple[str, tuple[float, float, float]]] = field(default_factory=list)  # (geom, joint pos in body)
    props: list[tuple[str, tuple[float, float, float]]] = field(default_factory=list)  # (geom, hub pos in body)


@dataclass
class Composition:
    """What :mod:`sim.world.model` needs besides the compiled model."""

    target: Mover
    distractor_cars: list[str] = field(default_factory=list)  # mocap body names
    distractor_people: list[str] = field(default_factory=list)
    movers: list[Mover] = field(default_factory=list)  # target first
    shadow_meshes: dict[str, list[str]] = field(default_factory=dict)  # shape -> mesh name per heading bin
    static_geoms: list[str] = field(default_factory=list)  # static meshes by material (tiles: static_<material>_<i>)


def static_mesh_name(material: str, tile: int | None = None) -> str:
    """The geom and mesh name of a material's merged town mesh (``static_ground``), or of its tile ``tile``
    (``static_ground_12``, with ``camera.cull``)."""
    return f"static_{material}" if tile is None else f"static_{material}_{tile}"


def merged_mesh_name(name: str) -> str:
    """The merged mesh a static tile's name belongs to (:func:`static_mesh_name` undone); other names as they are."""
    head, _, tail = name.rpartition("_")
    return head if name.startswith("static_") and tail.isdigit() and head != "static" else name


def _add_mesh(spec: mujoco.MjSpec, name: str, mb: MeshBuilder | tuple, normals: np.ndarray | None = None) -> None:
    v, uv, f = mb.arrays() if isinstance(mb, MeshBuilder) else mb
    mesh = spec.add_mesh(name=name, uservert=v.ravel().tolist(), usertexcoord=uv.ravel().tolist(),
                         userface=f.ravel().tolist(), userfacetexcoord=f.ravel().tolist(),
                         inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL)
    if normals is not None:
        mesh.usernormal = np.asarray(normals, float).ravel().tolist()
        mesh.userfacenormal = f.ravel().tolist()


def _visual_geom(parent, name: str | None, mesh: str, material: str | None, group: int, pos=(0, 0, 0), rgba=None):
    g = parent.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh, contype=0, conaffinity=0, group=group,
                        mass=0.0, pos=list(pos))
    if name:
        g.name = name
    if material:
        g.material = material
    if rgba is not None:
        g.rgba = list(rgba)
    return g


def _quat_from_xyaxes(x, y) -> list[float]:
    x, y = np.asarray(x, float), np.asarray(y, float)
    mat = np.column_stack([x, y, np.cross(x, y)])
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, mat.ravel())
    return q.tolist()


def _inertial(body, mass: float, diag) -> None:
    """Explicit inertia at the body origin: mass kg, principal moments (3,) kg m^2."""
    body.explicitinertial = True
    body.mass = mass
    body.inertia = list(diag)
    body.ipos = [0.0, 0.0, 0.0]
    body.iquat = [1.0, 0.0, 0.0, 0.0]


def _vehicle(spec: mujoco.MjSpec, cfg: SceneConfig) -> None:
    v, gb, cam = cfg.vehicle, cfg.gimbal, cfg.camera
    g = VEHICLE_GROUP
    arm = v.arm_m
    fovy = math.degrees(2 * math.atan(math.tan(math.radians(cam.hfov_deg) / 2) * cam.height / cam.width))
    yaw = math.radians(v.start_yaw_deg)
    uav = spec.worldbody.add_body(name="uav", pos=list(v.start_pos_m), quat=[math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
    uav.add_freejoint(name="uav_root")
    _inertial(uav, v.mass_kg, v.inertia_kgm2)

    def prim(body, kind, size, pos, rgba, quat=None):
        geom = body.add_geom(type=kind, size=list(size) + [0] * (3 - len(size)), pos=list(pos), rgba=list(rgba),
                             contype=0, conaffinity=0, group=g, mass=0.0)
        if quat is not None:
            geom.quat = quat
        return geom

    box, cyl = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER
    prim(uav, box, BODY_HALF_M, (0, 0, 0), (0.2, 0.2, 0.22, 1))
    prim(uav, box, NOSE_HALF_M, NOSE_POS_M, (0.9, 0.4, 0.1, 1))
    for i, ang in enumerate(ROTOR_ANGLES_DEG):
        a = math.radians(ang)
        x, y = arm * math.cos(a), arm * math.sin(a)
        prim(uav, box, (arm / 2, ARM_HALF_WIDTH_M, ARM_HALF_HEIGHT_M), (x / 2, y / 2, 0), (0.15, 0.15, 0.15, 1),
             [math.cos(a / 2), 0, 0, math.sin(a / 2)])
        prim(uav, cyl, (PROP_RADIUS_M, PROP_HALF_THICK_M), (x, y, PROP_Z_M), (0.7, 0.7, 0.7, 0.5))
        uav.add_site(name=f"rotor{i}", pos=[x, y, 0.03], size=[0.01, 0, 0])
    dist = cfg.disturbances
    parent = uav
    if dist.mount_compliant:  # vibration isolator: the gimbal hangs on a roll/pitch spring-damper
        parent = uav.add_body(name="gimbal_mount", pos=[0, 0, -0.04])
        for jn, axis in (("mount_roll", [1, 0, 0]), ("mount_pitch", [0, 1, 0])):
            parent.add_joint(name=jn, type=mujoco.mjtJoint.mjJNT_HINGE, axis=axis,
                             stiffness=dist.mount_stiffness_nm_per_rad, damping=dist.mount_damping_nms)
        _inertial(parent, 0.03, (1e-5, 1e-5, 1e-5))
    pan = parent.add_body(name="gimbal_pan", pos=[0, 0, -0.02 if dist.mount_compliant else GIMBAL_PAN_Z_M])
    joint_kw = dict(type=mujoco.mjtJoint.mjJNT_HINGE, damping=gb.damping_nms, armature=gb.armature_kgm2,
                    limited=mujoco.mjtLimited.mjLIMITED_TRUE)
    pan.add_joint(name="pan", axis=[0, 0, 1], range=[math.radians(gb.pan_range_deg[0]), math.radians(gb.pan_range_deg[1])],
                  **joint_kw)
    _inertial(pan, gb.pan_link_mass_kg, (1.2e-4, 1.2e-4, 1.6e-4))
    prim(pan, cyl, (GIMBAL_PAN_RADIUS_M, GIMBAL_PAN_HALF_M), (0, 0, 0), (0.1, 0.1, 0.1, 1))
    tilt = pan.add_body(name="gimbal_tilt", pos=[0, 0, GIMBAL_TILT_DZ_M])
    tilt.add_joint(name="tilt", axis=[0, 1, 0],
                   range=[math.radians(gb.tilt_range_deg[0]), math.radians(gb.tilt_range_deg[1])], **joint_kw)
    _inertial(tilt, gb.tilt_link_mass_kg, (6e-5, 8e-5, 6e-5))
    prim(tilt, box, GIMBAL_TILT_HALF_M, (0, 0, 0), (0.12, 0.12, 0.12, 1))
    q = _quat_from_xyaxes((0, -1, 0), (0, 0, 1))
    tilt.add_camera(name="gimbal_cam", pos=[0.036, 0, 0], quat=q, fovy=fovy)
    # re-aimed and zoomed every frame by sim.sensors.truth to measure occlusion at a useful resolution
    tilt.add_camera(name="truth_cam", pos=[0.036, 0, 0], quat=q, fovy=fovy)

    total = v.mass_kg + gb.pan_link_mass_kg + gb.tilt_link_mass_kg + (0.03 if dist.mount_compliant else 0.0)
    t_max = v.thrust_to_weight * total * GRAVITY / 4
    for i, sign in enumerate(ROTOR_YAW_SIGN):
        a = spec.add_actuator(name=f"motor{i}", target=f"rotor{i}", trntype=mujoco.mjtTrn.mjTRN_SITE,
                              gear=[0, 0, 1, 0, 0, sign * v.yaw_moment_per_thrust_m],
                              dyntype=mujoco.mjtDyn.mjDYN_FILTER, gaintype=mujoco.mjtGain.mjGAIN_FIXED,
                              biastype=mujoco.mjtBias.mjBIAS_NONE, ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
                              ctrlrange=[0, t_max])
        a.dynprm[0] = v.motor_tau_s
        a.gainprm[0] = 1.0
    rate = math.radians(gb.max_rate_dps)
    for j in ("pan", "tilt"):
        a = spec.add_actuator(name=f"{j}_servo", target=j, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                              ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE, ctrlrange=[-rate, rate],
                              forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE, forcerange=[-gb.max_torque_nm, gb.max_torque_nm])
        a.set_to_velocity(kv=gb.servo_gain_nms)


def _shadow_outlines(spec: mujoco.MjSpec, comp: Composition, shape: str, points: np.ndarray, offset: np.ndarray,
                     scale: float) -> None:
    """Precompute the shadow mesh of a mover of ``shape`` (its vertices (N, 3) in its frame) for each heading bin."""
    if shape in comp.shadow_meshes:
        return
    names = []
    for k in range(SHADOW_BINS):
        yaw = 2 * np.pi * k / SHADOW_BINS
        pts = points @ rot_z(yaw).T
        mb = MeshBuilder()
        town_mesh.shadow_layers(mb, town_mesh.cast_polygon(pts, offset), z0=0.0, scale=scale)
        name = f"shadow_{shape}_{k}"
        _add_mesh(spec, name, mb)
        names.append(name)
    comp.shadow_meshes[shape] = names


def offscreen_size(cfg: SceneConfig) -> tuple[int, int]:
    """Width, height of the model's off-screen render buffer, px: the scene camera's frame; every render must fit it."""
    return cfg.camera.width, cfg.camera.height


def build(cfg: SceneConfig, town: Town, rng: np.random.Generator, tex_rng: np.random.Generator,
          target_car_style: int = 0) -> tuple[mujoco.MjSpec, Composition]:
    """The scene's :class:`mujoco.MjSpec` (not compiled) and its :class:`Composition`.

    ``rng`` drives the movers' looks, ``tex_rng`` the atlas and the static
    meshes' random detail; ``target_car_style`` is the target car's body
    style (its look-alikes copy it).
    """
    env = cfg.environment
    spec = mujoco.MjSpec()
    spec.modelname = cfg.name
    spec.compiler.degree = False
    spec.option.timestep = 1.0 / cfg.rates.physics_hz
    spec.option.gravity = [0, 0, -GRAVITY]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    spec.stat.extent = 100.0
    spec.stat.center = [0, 0, 0]
    vis = spec.visual
    vis.global_.offwidth, vis.global_.offheight = offscreen_size(cfg)
    vis.quality.shadowsize = env.shadow_map_px
    vis.quality.offsamples = 0
    vis.map.znear = 0.0005
    vis.map.zfar = 6.0
    vis.map.haze = env.haze
    vis.map.shadowclip = 0.6
    vis.map.shadowscale = 0.6
    vis.headlight.active = 0
    sky = env.sky_brightness
    vis.rgba.haze = [0.8 * sky, 0.86 * sky, 0.94 * sky, 1.0]
    if env.visibility_m > 0:  # aerial perspective: linear fog to the haze colour from a twentieth of the way
        extent = spec.stat.extent
        vis.map.fogstart = 0.05 * env.visibility_m / extent
        vis.map.fogend = env.visibility_m / extent
        vis.rgba.fog = [0.8 * sky, 0.86 * sky, 0.94 * sky, 1.0]
        spec.add_numeric(name=FOG_FLAG, data=[1.0])  # fog is a renderer flag: tells the camera to switch it on

    # ---- atlas: town cells, then the movers' cells
    paints = [tuple(cfg.target.color)] + [c for c in CAR_COLORS if not np.allclose(c, cfg.target.color)]
    paints = paints[:models.PAINT_BANDS // 2]
    shirts = [tuple(cfg.target.color)] + list(_SHIRTS)
    atlas = Atlas(cells=ATLAS_CELLS, cell_px=env.texture_px // ATLAS_CELLS)
    town_mesh.add_town_cells(atlas, tex_rng)
    models.add_atlas_cells(atlas, tex_rng, paints, shirts, _PANTS, cfg.target.color)
    side = atlas.image.shape[0]
    tex = spec.add_texture(name="atlas", type=mujoco.mjtTexture.mjTEXTURE_2D, width=side, height=side, nchannel=3)
    tex.data = atlas.image.tobytes()
    for name, (specular, shininess) in _MATERIALS.items():
        mat = spec.add_material(name=name, specular=specular, shininess=shininess)
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "atlas"
    spec.add_material(name="prop_blur", rgba=[0.75, 0.75, 0.78, 0.3], specular=0.1, shininess=0.1)
    # the sky is a dome drawn after the town (depth-tested: free where the ground covers it) instead of a
    # skybox, which llvmpipe fills over the whole frame first. Its normals point down, away from every light,
    # so it shows emission plus ambient only; its colour cancels the ambient to give the texture's colour.
    dim = 1.0 / (1.0 + env.ambient)
    sky_mat = spec.add_material(name="sky", rgba=[dim, dim, dim, 1.0], emission=1.0, specular=0.0, shininess=0.0)
    sky_mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "sky"
    sky_rgb = [np.array(c) * 255 * sky for c in ((0.52, 0.68, 0.88), (0.88, 0.92, 0.97), (0.8, 0.86, 0.94))]
    pano = textures.sky_panorama(stream(cfg.seed, "sky"), *sky_rgb, env.haze, SKY_BELOW_DEG,
                                 width=min(2048, 4 * env.texture_px), height=min(512, env.texture_px))
    sky_tex = spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_2D, width=pano.shape[1],
                               height=pano.shape[0], nchannel=3)
    sky_tex.data = pano.tobytes()
    for name, layers in (("shadow", town_mesh.SHADOW_LAYERS), ("shadow_static", town_mesh.STATIC_SHADOW_LAYERS)):
        alpha = town_mesh.layer_alpha(env, len(layers))
        spec.add_material(name=name, rgba=[0.02, 0.02, 0.04, alpha], specular=0.0, shininess=0.0)

    # ---- static town
    static = town_mesh.build_static(town, env, atlas, paints, tex_rng)
    comp = Composition(target=Mover("target", cfg.target.kind, ""))
    for material, mb in static.by_material.items():
        if len(mb) == 0:
            continue
        pieces = split_into_tiles(*mb.arrays()) if cfg.camera.cull else [mb]
        for i, piece in enumerate(pieces):
            name = static_mesh_name(material, i if cfg.camera.cull else None)
            _add_mesh(spec, name, piece)
            _visual_geom(spec.worldbody, name, name, material, 0)
            comp.static_geoms.append(name)

    dome = sky_dome(SKY_RADIUS_M, SKY_BELOW_DEG, (0.0, 0.0, 1.0, 1.0))
    _add_mesh(spec, "sky_dome", dome, normals=np.tile([0.0, 0.0, -1.0], (len(dome[0]), 1)))
    _visual_geom(spec.worldbody, "sky_dome", "sky_dome", "sky", 0)

    # ---- movers
    offset = shadow_offset(env)
    shadows = env.shadows == "baked"

    def car_body(name: str, style: int, paint: int, group: int) -> Mover:
        body = spec.worldbody.add_body(name=name, mocap=True, pos=[0, 0, -10])
        key = f"car{style}_{paint}"
        mesh = f"mesh_{key}"
        if spec.mesh(mesh) is None:
            mb = models.car_mesh(atlas, style, paint)
            _add_mesh(spec, mesh, mb)
            if shadows:
                _shadow_outlines(spec, comp, f"car{style}", mb.arrays()[0], offset, 0.4)
        _visual_geom(body, f"{name}_car", mesh, "car", group)
        return Mover(name, "car", f"car{style}")

    def person_body(name: str, look: models.PersonLook, group: int) -> Mover:
        body = spec.worldbody.add_body(name=name, mocap=True, pos=[0, 0, -10])
        parts = models.person_parts(atlas, look)
        mover = Mover(name, "person", "person")
        key = f"{look.shirt}_{look.pants}_{look.skin}"
        for part, mb in parts.items():
            mesh = f"mesh_person_{part.split('_')[0]}_{key}"
            if spec.mesh(mesh) is None:
                _add_mesh(spec, mesh, mb)
            joint = models.PERSON_JOINTS.get(part, (0.0, 0.0, 0.0))
            _visual_geom(body, f"{name}_{part}", mesh, "person", group, pos=joint)
            if part in models.PERSON_JOINTS:
                mover.limbs.append((f"{name}_{part}", joint))
        if shadows and "person" not in comp.shadow_meshes:
            pts = np.vstack([mb.arrays()[0] + np.asarray(models.PERSON_JOINTS.get(p, (0, 0, 0))) for p, mb in parts.items()])
            _shadow_outlines(spec, comp, "person", pts, offset, 0.15)
        return mover

    kind = cfg.target.kind
    if kind == "car":
        comp.target = car_body("target", target_car_style, 0, 1)
    elif kind == "person":
        comp.target = person_body("target", models.PersonLook(0, 8, 11 + int(rng.integers(0, 3))), 1)
    else:
        body = spec.worldbody.add_body(name="target", mocap=True, pos=[0, 0, -10])
        frame = models.drone_frame(atlas)
        for part, mb in frame.items():
            _add_mesh(spec, f"mesh_drone_{part}", mb)
            _visual_geom(body, f"target_{part}", f"mesh_drone_{part}", "drone", 1)
        prop = models.prop_mesh(atlas)
        _add_mesh(spec, "mesh_prop", prop)
        _add_mesh(spec, "mesh_prop_disc", models.prop_disc_mesh(atlas))
        mover = Mover("target", "drone", "drone")
        for i, hub in enumerate(models.prop_hubs()):
            _visual_geom(body, f"target_prop{i}", "mesh_prop", "drone", 1, pos=tuple(hub))
            # at 5700 rpm a blade sweeps the whole disc within one exposure: a real camera sees it as a faint disc
            _visual_geom(body, f"target_prop{i}_blur", "mesh_prop_disc", "prop_blur", 1, pos=tuple(hub))
            mover.props.append((f"target_prop{i}", tuple(float(h) for h in hub)))
        if shadows:
            _shadow_outlines(spec, comp, "drone", np.vstack([mb.arrays()[0] for mb in frame.values()]), offset, 0.1)
        comp.target = mover
    comp.movers.append(comp.target)

    n_moving = max(env.distractor_cars - len(town.parked_cars), 0)
    lookalike_moving = env.lookalike_cars - env.lookalike_cars // 2 if kind == "car" else 0
    for i in range(n_moving):
        if i < lookalike_moving:
            style, paint = target_car_style, 0
        else:
            style, paint = int(rng.integers(0, len(models.CAR_STYLES))), int(rng.integers(1, len(paints)))
        comp.movers.append(car_body(f"traffic{i}", style, paint, 0))
        comp.distractor_cars.append(f"traffic{i}")
    for i in range(env.pedestrians):
        shirt = int(rng.integers(1, len(shirts))) if kind != "person" or i >= 2 else 0  # two look-alike walkers
        look = models.PersonLook(shirt, 8 + int(rng.integers(0, 3)), 11 + int(rng.integers(0, 3)))
        comp.movers.append(person_body(f"walker{i}", look, 0))
        comp.distractor_people.append(f"walker{i}")
    if shadows:
        for mv in comp.movers:
            body = spec.worldbody.add_body(name=f"{mv.body}_shadow", mocap=True, pos=[0, 0, -10])
            _visual_geom(body, f"{mv.body}_shadow", comp.shadow_meshes[mv.shape][0], "shadow", 0)

    # ---- light and vehicle
    el, az = math.radians(env.sun_elevation_deg), math.radians(env.sun_azimuth_deg)
    sun_dir = [-math.cos(el) * math.cos(az), -math.cos(el) * math.sin(az), -math.sin(el)]
    si = env.sun_intensity
    spec.worldbody.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, castshadow=env.shadows == "mapped",
                             pos=[0, 0, 80], dir=sun_dir, diffuse=[0.75 * si, 0.73 * si, 0.68 * si],
                             specular=[0.2, 0.2, 0.2], ambient=[env.ambient, env.ambient, env.ambient + 0.03])
    spec.worldbody.add_light(name="fill", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, castshadow=False, pos=[0, 0, 80],
                             dir=[0.3, 0.2, -1], diffuse=[0.18 * si, 0.19 * si, 0.22 * si], specular=[0, 0, 0])
    _vehicle(spec, cfg)
    return spec, comp
