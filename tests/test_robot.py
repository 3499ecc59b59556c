"""The Gen3 + sprayer model: kinematics against an independent chain, Jacobian against finite
differences, the MJCF against Kinova's table, settings, frames and physics sanity."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from vinespray.errors import ConfigError
from vinespray.robot import (
    ACTUATOR_NAMES,
    BASE_ACTUATOR,
    BASE_JOINT,
    JOINT_NAMES,
    KEY_SPRAY,
    Q_MAX,
    Q_MIN,
    Q_PREFERRED,
    QDOT_MAX,
    SPRAY_SITE,
    TAU_MAX,
    Gen3Sprayer,
    RobotConfig,
    SprayerConfig,
    load_model,
    model_xml,
)
from vinespray.robot.kinematics import manipulability
from vinespray.schema import from_mapping

# ---------------------------------------------------------------- independent reference chain
# Kinova's published frames: (translation parent -> child [m], rotation about x [rad]); every
# joint turns about the child's z axis; then bracelet -> tool flange.
TABLE = [
    ((0.0, 0.0, 0.15643), math.pi),
    ((0.0, 0.005375, -0.12838), math.pi / 2),
    ((0.0, -0.21038, -0.006375), -math.pi / 2),
    ((0.0, 0.006375, -0.21038), math.pi / 2),
    ((0.0, -0.20843, -0.006375), -math.pi / 2),
    ((0.0, 0.00017505, -0.10593), math.pi / 2),
    ((0.0, -0.10593, -0.00017505), -math.pi / 2),
]
FLANGE = ((0.0, 0.0, -0.061525), math.pi)
MASSES = {
    "arm_base": 1.697,
    "shoulder": 1.3773,
    "half_arm_1": 1.1636,
    "half_arm_2": 1.1636,
    "forearm": 0.9302,
    "wrist_1": 0.6781,
    "wrist_2": 0.6781,
    "bracelet": 0.5,
}


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def transform(rot: np.ndarray, pos) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = pos
    return out


def chain_flange(q) -> np.ndarray:
    pose = np.eye(4)
    for (pos, ax), qi in zip(TABLE, q, strict=True):
        pose = pose @ transform(rot_x(ax), pos) @ transform(rot_z(qi), (0, 0, 0))
    return pose @ transform(rot_x(FLANGE[1]), FLANGE[0])


def chain_spray(q, offset=(0.0, 0.076, 0.48), angle_deg=-30.0, distance=0.35) -> np.ndarray:
    stick = transform(rot_x(math.radians(angle_deg)), offset)
    return chain_flange(q) @ stick @ transform(np.eye(3), (0.0, 0.0, distance))


def chain_roll(pose: np.ndarray) -> float:
    # the documented definition: atan2(x_s . e_z, y_s . e_z)
    return math.atan2(pose[2, 0], pose[2, 1])


@pytest.fixture(scope="module")
def arm() -> Gen3Sprayer:
    return Gen3Sprayer()


def random_poses(n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.uniform(Q_MIN * 0.5, Q_MAX * 0.5) for _ in range(n)]


# ------------------------------------------------------------------------ forward kinematics
def test_flange_height_at_zero_is_published_value(arm):
    pose = arm.flange_pose(np.zeros(7))
    # sum of the table's z offsets: 1.187385 m; Kinova quotes 1.187 m
    assert pose[2, 3] == pytest.approx(1.187385, abs=1e-9)
    assert pose[2, 3] == pytest.approx(1.187, abs=1e-3)
    np.testing.assert_allclose(pose[:3, :3], np.eye(3), atol=1e-12)


def test_preferred_pose_puts_spray_frame_beside_the_arm(arm):
    pose = arm.spray_pose(Q_PREFERRED)
    np.testing.assert_allclose(pose[:3, 3], [0.0, 0.858, 0.638], atol=2e-3)
    direction = pose[:3, 2]
    assert direction[1] > 0.9  # towards the canopy (+y), about 18 deg upwards
    assert abs(arm.roll(Q_PREFERRED)) < 1e-9
    assert abs(pose[:3, 3][1] - arm.config.canopy_y_arm) < 5e-3  # default canopy plane


@pytest.mark.parametrize("q", [np.zeros(7), Q_PREFERRED, *random_poses(6, seed=1)])
def test_forward_kinematics_matches_independent_chain(arm, q):
    np.testing.assert_allclose(arm.flange_pose(q), chain_flange(q), atol=1e-12)
    np.testing.assert_allclose(arm.spray_pose(q), chain_spray(q), atol=1e-12)


def test_hand_checked_poses(arm):
    # q = 0: all links stacked; the lateral offsets add up to y = -(0.005375 + 3 * 0.006375
    # + 2 * 0.00017505) = -0.0248501 m
    y0, z0 = -0.0248501, 1.187385
    np.testing.assert_allclose(arm.flange_pose(np.zeros(7))[:3, 3], [0.0, y0, z0], atol=1e-9)
    # joint 1 turns about the shoulder z axis, which points down: +90 deg turns the arm by
    # -90 deg about the world z axis, (x, y) -> (y, -x)
    q = np.array([math.pi / 2, 0, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(arm.flange_pose(q)[:3, 3], [y0, 0.0, z0], atol=1e-9)
    # joint 2 (origin at y = -0.005375, z = 0.15643 + 0.12838) turns about world +y at q = 0:
    # +90 deg maps a point (x, y, z) relative to it to (z, y, -x)
    j2 = np.array([0.0, -0.005375, 0.28481])
    q = np.array([0, math.pi / 2, 0, 0, 0, 0, 0])
    rel = np.array([0.0, y0, z0]) - j2
    pose = arm.flange_pose(q)
    np.testing.assert_allclose(pose[:3, 3], j2 + np.array([rel[2], rel[1], -rel[0]]), atol=1e-9)
    np.testing.assert_allclose(pose[:3, 2], [1.0, 0.0, 0.0], atol=1e-12)  # tool axis forward


def test_spray_frame_in_flange_frame(arm):
    for q in (np.zeros(7), Q_PREFERRED):
        rel = np.linalg.inv(arm.flange_pose(q)) @ arm.spray_pose(q)
        np.testing.assert_allclose(rel[:3, 3], [0.0, 0.251, 0.7831], atol=1e-4)
        np.testing.assert_allclose(rel[:3, 2], [0.0, 0.5, math.sqrt(3) / 2], atol=1e-12)


def test_sprayer_settings_change_the_model():
    cfg = SprayerConfig(stick_offset=(0.01, 0.05, 0.3), stick_angle_deg=-45.0, spray_distance=0.5)
    arm = Gen3Sprayer(RobotConfig(sprayer=cfg))
    for q in random_poses(3, seed=2):
        want = chain_spray(q, offset=(0.01, 0.05, 0.3), angle_deg=-45.0, distance=0.5)
        np.testing.assert_allclose(arm.spray_pose(q), want, atol=1e-12)


# -------------------------------------------------------------------------------- Jacobian
@pytest.mark.parametrize("q", [Q_PREFERRED, *random_poses(5, seed=3)])
def test_task_jacobian_matches_finite_differences(arm, q):
    jac = arm.task_jacobian(q)
    h = 1e-6
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = h
        dp = (arm.spray_position(q + dq) - arm.spray_position(q - dq)) / (2 * h)
        droll = (arm.roll(q + dq) - arm.roll(q - dq)) / (2 * h)
        np.testing.assert_allclose(jac[:3, j], dp, atol=1e-7)
        assert jac[3, j] == pytest.approx(droll, abs=1e-7)


def test_angular_jacobian_matches_finite_rotation(arm):
    q = random_poses(1, seed=4)[0]
    jac = arm.spray_jacobian(q)
    h = 1e-6
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = h
        r_plus = arm.spray_pose(q + dq)[:3, :3]
        r_minus = arm.spray_pose(q - dq)[:3, :3]
        skew = (r_plus - r_minus) @ arm.spray_pose(q)[:3, :3].T / (2 * h)
        omega = [skew[2, 1], skew[0, 2], skew[1, 0]]
        np.testing.assert_allclose(jac[3:, j], omega, atol=1e-7)


def test_roll_rate_is_spin_about_spray_direction_when_it_is_horizontal(arm):
    # find joint 6 such that the spray direction is horizontal, by bisection
    def elevation(a: float) -> float:
        q = Q_PREFERRED.copy()
        q[5] = a
        return float(arm.spray_direction(q)[2])

    lo, hi = -2.0, -0.7211
    assert elevation(lo) * elevation(hi) < 0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if elevation(lo) * elevation(mid) <= 0:
            hi = mid
        else:
            lo = mid
    q = Q_PREFERRED.copy()
    q[5] = 0.5 * (lo + hi)
    z_s = arm.spray_direction(q)
    assert abs(z_s[2]) < 1e-12
    spin = z_s @ arm.spray_jacobian(q)[3:]
    np.testing.assert_allclose(arm.task_jacobian(q)[3], spin, atol=1e-9)
    # tilted (at q_d, 18 deg up) the two differ
    spin_d = arm.spray_direction(Q_PREFERRED) @ arm.spray_jacobian(Q_PREFERRED)[3:]
    assert np.abs(arm.task_jacobian(Q_PREFERRED)[3] - spin_d).max() > 1e-2


def test_roll_sign_and_value(arm):
    # turning the last joint turns the spray frame about the flange z axis; the roll changes
    # by the same angle only if the stick is aligned, so compare with the independent chain
    for q7 in (-0.4, 0.2, 1.0):
        q = Q_PREFERRED.copy()
        q[6] += q7
        assert arm.roll(q) == pytest.approx(chain_roll(chain_spray(q)), abs=1e-12)


def test_manipulability(arm):
    jac = arm.task_jacobian(Q_PREFERRED)
    assert arm.manipulability(Q_PREFERRED) == pytest.approx(
        math.sqrt(np.linalg.det(jac @ jac.T)), rel=1e-12
    )
    assert arm.manipulability(np.zeros(7)) < 1e-6  # stretched straight up: singular
    for q in random_poses(200, seed=11):  # the Cholesky product against numpy's LU determinant
        jac = arm.task_jacobian(q)
        want = math.sqrt(max(np.linalg.det(jac @ jac.T), 0.0))
        assert manipulability(jac) == pytest.approx(want, rel=1e-9, abs=1e-15)
    assert manipulability(np.zeros((4, 7))) == 0.0
    assert manipulability(np.eye(4, 7)) == 1.0
    bad = np.eye(4, 7)
    bad[2, 3] = math.nan
    assert math.isnan(manipulability(bad))  # bad data, not a singularity


def test_evaluate_returns_consistent_buffers(arm):
    q = random_poses(1, seed=5)[0]
    p, roll, jac = arm.evaluate(q)
    np.testing.assert_allclose(p, chain_spray(q)[:3, 3], atol=1e-12)
    assert roll == pytest.approx(chain_roll(chain_spray(q)), abs=1e-12)
    np.testing.assert_allclose(jac, arm.task_jacobian(q), atol=0)


# ------------------------------------------------------------------------------ the MJCF
def test_model_matches_published_table():
    model = load_model()
    assert model.nq == 8 and model.nv == 8 and model.nu == 8
    assert model.opt.gravity[2] == pytest.approx(-9.81)
    for i, name in enumerate(JOINT_NAMES):
        joint = model.joint(name)
        body = model.body(int(joint.bodyid[0]))
        pos, angle = TABLE[i]
        np.testing.assert_allclose(body.pos, pos, atol=1e-12)
        np.testing.assert_allclose(body.quat, [math.cos(angle / 2), math.sin(angle / 2), 0, 0],
                                   atol=1e-12)  # fmt: skip
        np.testing.assert_allclose(joint.axis, [0, 0, 1])
        np.testing.assert_allclose(joint.range, [Q_MIN[i], Q_MAX[i]])
        actuator = model.actuator(ACTUATOR_NAMES[i])
        assert int(actuator.trnid[0]) == joint.id
        np.testing.assert_allclose(actuator.ctrlrange, [-QDOT_MAX[i], QDOT_MAX[i]])
        np.testing.assert_allclose(actuator.forcerange, [-TAU_MAX[i], TAU_MAX[i]])
    np.testing.assert_allclose(Q_MAX[[1, 3, 5]], [2.24, 2.57, 2.09])
    np.testing.assert_allclose(QDOT_MAX, [1.3963] * 4 + [1.2218] * 3)
    np.testing.assert_allclose(TAU_MAX, [39.0] * 4 + [9.0] * 3)
    for body, mass in MASSES.items():
        assert model.body(body).mass[0] == pytest.approx(mass, rel=1e-9)
        assert np.all(model.body(body).inertia > 0)
    assert model.joint(BASE_JOINT).type[0] == mujoco.mjtJoint.mjJNT_SLIDE
    assert int(model.actuator(BASE_ACTUATOR).trnid[0]) == model.joint(BASE_JOINT).id


def test_world_frame_matches_physics_model():
    cfg = RobotConfig(mount_offset=(0.1, -0.05, 0.5), canopy_y=0.9)
    arm = Gen3Sprayer(cfg)
    model = load_model(cfg)
    data = mujoco.MjData(model)
    q = random_poses(1, seed=6)[0]
    data.qpos[:] = [1.7, *q]
    mujoco.mj_kinematics(model, data)
    site = model.site(SPRAY_SITE).id
    pose = arm.spray_pose_world(q, base_x=1.7)
    np.testing.assert_allclose(pose[:3, 3], data.site_xpos[site], atol=1e-12)
    np.testing.assert_allclose(pose[:3, :3], data.site_xmat[site].reshape(3, 3), atol=1e-12)
    np.testing.assert_allclose(arm.to_arm(arm.to_world([0.1, 0.2, 0.3], 1.7), 1.7),
                               [0.1, 0.2, 0.3])  # fmt: skip
    assert cfg.canopy_y_arm == pytest.approx(0.95)


def test_model_xml_round_trip():
    cfg = RobotConfig(sprayer=SprayerConfig(spray_distance=0.4))
    model = mujoco.MjModel.from_xml_string(model_xml(cfg))
    data = mujoco.MjData(model)
    data.qpos[1:] = Q_PREFERRED
    mujoco.mj_kinematics(model, data)
    want = Gen3Sprayer(cfg).spray_pose_world(Q_PREFERRED)
    np.testing.assert_allclose(data.site_xpos[model.site(SPRAY_SITE).id], want[:3, 3], atol=1e-9)


def test_spraying_pose_has_no_contacts_but_the_ground_is_solid():
    model = load_model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(KEY_SPRAY).id)
    mujoco.mj_forward(model, data)
    assert data.ncon == 0
    data.qpos[1:] = [0.0, 2.0, 0, 0.5, 0, 0, 0]  # arm bent down over the hull, stick in the ground
    mujoco.mj_forward(model, data)
    pairs = {frozenset((model.geom(c.geom1).name, model.geom(c.geom2).name)) for c in data.contact}
    assert frozenset(("ground", "stick")) in pairs
    assert frozenset(("hull", "wrist_1_tube")) in pairs


def test_physics_holds_pose_and_follows_velocity_servos():
    model = load_model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(KEY_SPRAY).id)
    for _ in range(500):  # 1 s at 2 ms with zero commands under gravity
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(data.qpos[1:], Q_PREFERRED, atol=1e-6)
    command = np.array([0.3, 0.4, -0.3, 0.5, -0.4, 0.8, -0.8, 0.8])
    data.ctrl[:] = command
    for _ in range(250):
        mujoco.mj_step(model, data)
        assert np.all(np.abs(data.actuator_force[1:]) <= TAU_MAX + 1e-9)
    np.testing.assert_allclose(data.qvel, command, atol=0.02)
    # a 1 ms step stays stable under a fast sine command
    model.opt.timestep = 0.001
    for k in range(2000):
        data.ctrl[:] = command * math.sin(0.01 * k)
        mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.qpos)) and np.abs(data.qvel).max() < 2.0


# --------------------------------------------------------------------------------- settings
def test_settings_are_validated():
    with pytest.raises(ConfigError, match="spray_distance"):
        SprayerConfig(spray_distance=-0.1)
    with pytest.raises(ConfigError, match="stick_angle_deg"):
        SprayerConfig(stick_angle_deg=float("nan"))
    with pytest.raises(ConfigError, match="mount_offset"):
        RobotConfig(mount_offset=(0.0, 0.0, 0.1))
    with pytest.raises(ConfigError, match="canopy_y"):
        RobotConfig(canopy_y=-1.0)
    cfg = from_mapping(RobotConfig, {"sprayer": {"spray_distance": 0.3}, "canopy_y": 0.8})
    assert cfg.sprayer.spray_distance == 0.3 and cfg.canopy_y == 0.8
    with pytest.raises(ConfigError, match=r"sprayer\.nozzle"):
        from_mapping(RobotConfig, {"sprayer": {"nozzle": 1}})


def test_spray_point_direction_matches_the_pose() -> None:
    arm = Gen3Sprayer()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = arm.q_preferred + rng.normal(0.0, 0.3, 7)
        p, d = arm.spray_point_direction(q)
        pose = arm.spray_pose(q)
        assert np.allclose(p, pose[:3, 3], atol=1e-15)
        assert np.allclose(d, pose[:3, 2], atol=1e-15)


def test_limits_are_read_from_the_mjcf() -> None:
    """One source of truth: the joint ranges, servo limits and preferred pose of the MJCF,
    parsed here independently of MuJoCo."""
    import xml.etree.ElementTree as ET

    from vinespray.robot import MODEL_PATH, template_limits

    tree = ET.parse(MODEL_PATH).getroot()
    defaults = {
        d.get("class"): d.find("velocity").attrib
        for d in tree.iter("default")
        if d.get("class")
        if d.find("velocity") is not None
    }
    joints = {j.get("name"): j for j in tree.iter("joint")}
    limits = template_limits()
    assert limits.n_joints == 7
    for i in range(7):
        joint = joints[f"joint_{i + 1}"]
        lo, hi = (float(v) for v in joint.get("range").split())
        assert (limits.q_min[i], limits.q_max[i]) == (lo, hi)
        servo = defaults[joint.get("class")]
        assert limits.qdot_max[i] == float(servo["ctrlrange"].split()[1])
        assert limits.tau_max[i] == float(servo["forcerange"].split()[1])
    key = next(k for k in tree.iter("key") if k.get("name") == "spray")
    np.testing.assert_array_equal(
        limits.q_preferred, [float(v) for v in key.get("qpos").split()][1:]
    )
    hull = next(g for g in tree.iter("geom") if g.get("name") == "hull")
    size = [float(v) for v in hull.get("size").split()]
    assert limits.hull_half == (size[0], size[1])
