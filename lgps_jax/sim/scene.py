"""The simulated work cell: table, Franka Panda (MuJoCo Menagerie's ``mjx_panda.xml``), camera, one object.

One ``mujoco.MjModel`` serves both physics back ends (C MuJoCo and MJX), so every collision pair in
it must be one MJX implements: object parts collide through boxes, capsules and spheres only (MJX
has no cylinder-box or ellipsoid-box test, and the Panda's finger pads are boxes). Each part is two
geoms: a visual one of the part's true shape (group 1, no contact, no mass; the camera and the
part segmentation see it) and a collision one carrying the part's mass (group 3, hidden in renders;
a box standing in for cylinders and ellipsoids).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import mujoco
import numpy as np

from lgps_jax.sim.camera import Camera
from lgps_jax.sim.objects import ObjectSpec, Part

CAMERA_NAME = "overhead"
GRIPPER_SITE = "gripper"
ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("finger_joint1", "finger_joint2")
VISUAL_GROUP = 1
COLLISION_GROUP = 3

# Menagerie's "home" key of mjx_single_cube.xml: hand above the table, pointing down, fingers open.
HOME_ARM = (0.0, 0.3, 0.0, -1.57079, 0.0, 2.0, -0.7853)
FINGER_OPEN = 0.04  # finger joint travel (m); the Panda opens to 2 x 4 cm

_GEOM = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
}


@dataclasses.dataclass(frozen=True)
class SceneConfig:
    """The work cell.

    Attributes:
      camera: the overhead camera.
      timestep: physics step (s); MJX-friendly settings follow Menagerie's mjx_scene.xml.
      solver_iterations, ls_iterations: constraint solver budget (both back ends).
      table_half_size: half extent (m) of the table top around the camera's foot point.
      friction: sliding friction of object parts and table.
      torsional_friction: resistance (m) to spinning about a contact normal. Without it (condim 3) an
        object held between two pads pivots freely about the closing axis, so every held tool swings.
      grip_gain: position gain (N/m) of the gripper actuator. Menagerie's 350 squeezes a 2 cm handle
        with only ~3.5 N; the real Franka Hand holds with 70 N.
      gravity_compensation: whether the robot's bodies are gravity-compensated (MuJoCo's
        ``gravcomp``), as the Panda's own controller compensates its arm and hand. Without it
        Menagerie's position servos hold the gripper 14-24 mm off its target in the plane and
        ~20 mm low, more than a mug's clearance between the jaws.
    """

    camera: Camera = Camera()
    timestep: float = 0.005
    solver_iterations: int = 6
    ls_iterations: int = 8
    table_half_size: float = 0.45
    friction: float = 1.0
    torsional_friction: float = 0.02
    grip_gain: float = 3000.0
    gravity_compensation: bool = True


@dataclasses.dataclass(frozen=True, eq=False)
class SimScene:
    """A compiled work cell with one object, and the indices the rest of the package reads.

    Attributes:
      model: the compiled ``mujoco.MjModel``.
      obj: the object in it.
      config: what built it.
      object_body: the object's body id.
      object_qpos: ``(7,)`` qpos indices of the object's free joint (position, quaternion w x y z).
      arm_qpos: ``(7,)`` qpos indices of the arm joints; ``finger_qpos`` ``(2,)`` of the fingers.
      visual_geoms, collision_geoms: ``(P,)`` geom ids of each part, in ``obj.parts`` order.
      gripper_site: id of the site between the fingertips.
    """

    model: mujoco.MjModel
    obj: ObjectSpec
    config: SceneConfig
    object_body: int
    object_qpos: np.ndarray
    arm_qpos: np.ndarray
    finger_qpos: np.ndarray
    visual_geoms: np.ndarray
    collision_geoms: np.ndarray
    gripper_site: int

    @property
    def camera(self) -> Camera:
        return self.config.camera

    @property
    def home_ctrl(self) -> np.ndarray:
        """``(nu,)`` controls that hold the arm at home with the fingers open."""
        return np.array([*HOME_ARM, FINGER_OPEN])


def panda_spec(menagerie_root: str | Path | None = None) -> mujoco.MjSpec:
    """Menagerie's ``mjx_panda.xml`` as an editable spec.

    ``menagerie_root`` is a folder holding ``franka_emika_panda/``; without it the
    ``mujoco-menagerie`` package decides (env ``MENAGERIE_ROOT``, else its download cache).
    """
    import mujoco_menagerie as mm

    robot = mm.get("franka_emika_panda")
    if menagerie_root is not None:
        path = Path(menagerie_root) / robot.name / robot.entry("mjx_panda").file
        if not path.is_file():
            raise FileNotFoundError(
                f"{path}: not found; expected menagerie_root={menagerie_root} to hold franka_emika_panda/mjx_panda.xml"
            )
        return mujoco.MjSpec.from_file(str(path))
    try:
        return robot.spec("mjx_panda")
    except mm.MenagerieError as e:
        raise FileNotFoundError(
            f"the Franka Panda of MuJoCo Menagerie could not be found ({e}). Set MENAGERIE_ROOT=/path/to/menagerie "
            f"(the folder holding franka_emika_panda/, e.g. shared/menagerie) or pass menagerie_root=; "
            f"MENAGERIE_ROOT is now {os.environ.get('MENAGERIE_ROOT')!r}"
        ) from e


def _collision_shape(part: Part) -> tuple[str, tuple[float, float, float]]:
    """The MJX-collidable stand-in of a part: its own shape, or a box of the same cross-section area."""
    if part.shape in ("box", "capsule", "sphere"):
        return part.shape, part.size
    if part.shape == "cylinder":
        side = part.size[0] * np.sqrt(np.pi) / 2  # a square of the disc's area
        return "box", (side, side, part.size[1])
    side = np.asarray(part.size) * (np.pi / 6) ** (1 / 3)  # a box of the ellipsoid's volume
    return "box", tuple(side)


def build_scene(
    obj: ObjectSpec, config: SceneConfig = SceneConfig(), menagerie_root: str | Path | None = None
) -> SimScene:
    """Compiles the work cell with ``obj`` (placed at the camera's foot point; poses come from qpos)."""
    spec = panda_spec(menagerie_root)
    spec.modelname = f"lgps_{obj.name}"
    if config.gravity_compensation:
        # Only the robot's bodies exist yet; the object added below stays under gravity. On the spec,
        # since the compiler counts them (model.ngravcomp) and with none the force is never applied.
        for robot_body in spec.worldbody.find_all(mujoco.mjtObj.mjOBJ_BODY):
            robot_body.gravcomp = 1.0
    spec.option.timestep = config.timestep
    spec.option.iterations = config.solver_iterations
    spec.option.ls_iterations = config.ls_iterations
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    # One sun plus a dim headlight; Menagerie's own "top" light would wash the table out.
    for light in spec.lights:
        light.active = 0
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    spec.visual.headlight.diffuse = [0.25, 0.25, 0.25]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    spec.visual.map.znear = 0.01
    cam = config.camera
    spec.visual.global_.offwidth = max(cam.width, 640)
    spec.visual.global_.offheight = max(cam.height, 480)

    gripper = spec.actuator("actuator8")
    gripper.gainprm[0] = config.grip_gain
    gripper.biasprm[1] = -config.grip_gain

    world = spec.worldbody
    foot = [cam.position[0], cam.position[1], 0.0]
    world.add_geom(
        name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=foot,
        size=[config.table_half_size, config.table_half_size, 0.05], rgba=[0.78, 0.68, 0.55, 1.0],
        friction=[config.friction, 0.005, 0.0001], group=0,
    )
    world.add_light(name="sun", pos=[foot[0], foot[1], 1.5], dir=[0.2, 0.1, -1.0],
                    type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, diffuse=[0.45, 0.45, 0.45], specular=[0.1, 0.1, 0.1],
                    castshadow=True)
    world.add_camera(name=CAMERA_NAME, pos=list(cam.position), xyaxes=[1, 0, 0, 0, 1, 0], fovy=cam.fovy_degrees)

    body = world.add_body(name="object", pos=foot)
    body.add_freejoint(name="object_free")
    for part in obj.parts:
        body.add_geom(
            name=f"{part.name}_visual", type=_GEOM[part.shape], size=list(part.size), pos=list(part.pos),
            quat=list(part.quat), rgba=list(part.rgba), contype=0, conaffinity=0, group=VISUAL_GROUP, mass=0.0,
        )
        shape, size = _collision_shape(part)
        body.add_geom(
            name=f"{part.name}_collision", type=_GEOM[shape], size=list(size), pos=list(part.pos),
            quat=list(part.quat), mass=part.mass, contype=1, conaffinity=1, condim=4, group=COLLISION_GROUP,
            friction=[config.friction, config.torsional_friction, 0.0001], solref=[0.01, 1.0], rgba=[1, 0, 0, 0.3],
        )
    model = spec.compile()

    def ids(kind, names):
        return np.array([mujoco.mj_name2id(model, kind, n) for n in names])

    joint = mujoco.mjtObj.mjOBJ_JOINT
    return SimScene(
        model=model,
        obj=obj,
        config=config,
        object_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object"),
        object_qpos=model.jnt_qposadr[ids(joint, ["object_free"])[0]] + np.arange(7),
        arm_qpos=model.jnt_qposadr[ids(joint, ARM_JOINTS)],
        finger_qpos=model.jnt_qposadr[ids(joint, FINGER_JOINTS)],
        visual_geoms=ids(mujoco.mjtObj.mjOBJ_GEOM, [f"{p.name}_visual" for p in obj.parts]),
        collision_geoms=ids(mujoco.mjtObj.mjOBJ_GEOM, [f"{p.name}_collision" for p in obj.parts]),
        gripper_site=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, GRIPPER_SITE),
    )


def reset_data(scene: SimScene, object_pose) -> mujoco.MjData:
    """Fresh ``MjData``: arm at home, fingers open, object at ``object_pose`` ``(7,)`` [x y z qw qx qy qz]."""
    object_pose = np.asarray(object_pose, dtype=float)
    if object_pose.shape != (7,) or not np.isfinite(object_pose).all():
        raise ValueError(f"object pose {object_pose}; expected 7 finite numbers [x, y, z, qw, qx, qy, qz]")
    data = mujoco.MjData(scene.model)
    data.qpos[scene.arm_qpos] = HOME_ARM
    data.qpos[scene.finger_qpos] = FINGER_OPEN
    data.qpos[scene.object_qpos] = np.concatenate([object_pose[:3], object_pose[3:] / np.linalg.norm(object_pose[3:])])
    data.ctrl[:] = scene.home_ctrl
    mujoco.mj_forward(scene.model, data)
    return data
