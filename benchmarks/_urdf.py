"""MJCF -> URDF for the peers that load URDF (placo, pink, the Robotics Toolbox), and the
check of its kinematics against MuJoCo through pinocchio.

``mjcf_to_urdf`` writes a compiled ``mujoco.MjModel`` as URDF: bodies -> links with their
inertials, hinge/slide -> revolute/prismatic with axis, position and velocity limits, body
offsets -> joint origins, the free joint -> floating base, sites -> fixed child links of
the same name (``<name>_site`` if a body has that name).
"""

from __future__ import annotations

import mujoco
import numpy as np


def _quat_to_mat(q: np.ndarray) -> np.ndarray:
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, np.asarray(q, dtype=float))
    return r.reshape(3, 3)


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF rpy (R = Rz(y) Ry(p) Rx(r))."""
    p = float(np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0])))
    r = float(np.arctan2(R[2, 1], R[2, 2]))
    y = float(np.arctan2(R[1, 0], R[0, 0]))
    return r, p, y


def _origin(pos: np.ndarray, quat: np.ndarray) -> str:
    xyz = " ".join(repr(float(x)) for x in pos)
    rpy = " ".join(repr(x) for x in _rpy(_quat_to_mat(quat)))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def site_link(m: mujoco.MjModel, s: int) -> str:
    """URDF link of site ``s``: its name, or ``<name>_site`` if a body has that name."""
    n = m.site(s).name
    bodies = {m.body(b).name for b in range(m.nbody)}
    return f"{n}_site" if n in bodies else n


def mjcf_to_urdf(model: mujoco.MjModel, velocity: dict[str, float]) -> tuple[str, bool]:
    """URDF of a compiled model (see the module docstring); returns (text, floating)."""
    m = model
    floating = False
    for b in range(1, m.nbody):
        n = int(m.body_jntnum[b])
        if n > 1:
            raise ValueError(f"body {m.body(b).name}: {n} joints (one per body supported)")
        if n == 1:
            j = int(m.body_jntadr[b])
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                if m.body_parentid[b] != 0:
                    raise ValueError("free joint below the world")
                floating = True
            elif m.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL:
                raise ValueError("ball joints are not supported")
            elif np.any(m.jnt_pos[j] != 0):
                raise ValueError(f"joint {m.joint(j).name}: pos != 0 is not supported")
    roots = [b for b in range(1, m.nbody) if m.body_parentid[b] == 0]
    if floating and len(roots) != 1:
        raise ValueError("a floating model must have a single root body")
    out = ['<?xml version="1.0"?>', '<robot name="robot">']

    def link(name: str, b: int | None) -> None:
        if b is None or m.body_mass[b] <= 0:
            out.append(f'  <link name="{name}"/>')
            return
        i = m.body_inertia[b]
        out.append(
            f'  <link name="{name}"><inertial>{_origin(m.body_ipos[b], m.body_iquat[b])}'
            f'<mass value="{float(m.body_mass[b])!r}"/><inertia ixx="{float(i[0])!r}" '
            f'iyy="{float(i[1])!r}" izz="{float(i[2])!r}" ixy="0" ixz="0" iyz="0"/>'
            "</inertial></link>"
        )

    names = {b: m.body(b).name for b in range(m.nbody)}
    if not floating:
        link(names[0], None)
    for b in range(1, m.nbody):
        link(names[b], b)
        parent = int(m.body_parentid[b])
        if floating and parent == 0:
            continue  # the root link: pinocchio / placo add the free flyer
        org = _origin(m.body_pos[b], m.body_quat[b])
        head = f'  <joint name="{{}}" type="{{}}"><parent link="{names[parent]}"/>'
        head += f'<child link="{names[b]}"/>{org}'
        if m.body_jntnum[b] == 0:
            out.append(head.format(f"{names[b]}_fixed", "fixed") + "</joint>")
            continue
        j = int(m.body_jntadr[b])
        jn = m.joint(j).name
        kind = "revolute" if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE else "prismatic"
        lo, hi = (m.jnt_range[j] if m.jnt_limited[j] else (-1e3, 1e3)).tolist()
        if not m.jnt_limited[j] and kind == "revolute":
            kind = "continuous"
        axis = " ".join(repr(float(x)) for x in m.jnt_axis[j])
        vel = float(velocity.get(jn, 1e3))
        out.append(
            head.format(jn, kind) + f'<axis xyz="{axis}"/><limit lower="{lo!r}" '
            f'upper="{hi!r}" velocity="{vel!r}" effort="1e3"/></joint>'
        )
    for s in range(m.nsite):
        sn = site_link(m, s)
        out.append(f'  <link name="{sn}"/>')
        out.append(
            f'  <joint name="{sn}_site" type="fixed"><parent link="{names[m.site_bodyid[s]]}"/>'
            f'<child link="{sn}"/>{_origin(m.site_pos[s], m.site_quat[s])}</joint>'
        )
    out.append("</robot>")
    return "\n".join(out) + "\n", floating


def q_mj_to_pin(pmodel, m: mujoco.MjModel, q: np.ndarray, floating: bool) -> np.ndarray:
    """MuJoCo qpos -> pinocchio q (free flyer quaternion wxyz -> xyzw; joints by name)."""
    qp = np.zeros(pmodel.nq)
    for j in range(m.njnt):
        a = m.jnt_qposadr[j]
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            qp[:3] = q[a : a + 3]
            qp[3:6] = q[a + 4 : a + 7]
            qp[6] = q[a + 3]
        else:
            qp[pmodel.joints[pmodel.getJointId(m.joint(j).name)].idx_q] = q[a]
    return qp


def check_fk(urdf_path: str, m: mujoco.MjModel, floating: bool, trials: int = 50) -> float:
    """Max |pinocchio - MuJoCo| over site poses and subtree CoMs, random configurations."""
    import pinocchio as pin

    pm = (
        pin.buildModelFromUrdf(urdf_path, pin.JointModelFreeFlyer())
        if floating
        else pin.buildModelFromUrdf(urdf_path)
    )
    pd = pm.createData()
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(trials):
        q = np.zeros(m.nq)
        for j in range(m.njnt):
            a = m.jnt_qposadr[j]
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                q[a : a + 3] = rng.uniform(-1, 1, 3)
                qu = rng.normal(size=4)
                q[a + 3 : a + 7] = qu / np.linalg.norm(qu)
            else:
                lo, hi = m.jnt_range[j] if m.jnt_limited[j] else (-3.0, 3.0)
                q[a] = rng.uniform(lo, hi)
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        qp = q_mj_to_pin(pm, m, q, floating)
        pin.framesForwardKinematics(pm, pd, qp)
        for s in range(m.nsite):
            T = pd.oMf[pm.getFrameId(site_link(m, s))]
            worst = max(worst, float(np.abs(T.translation - d.site_xpos[s]).max()))
            worst = max(worst, float(np.abs(T.rotation - d.site_xmat[s].reshape(3, 3)).max()))
        # Subtree CoMs of every joint (pinocchio leaves out what is welded to the universe).
        pin.centerOfMass(pm, pd, qp, True)
        for i in range(1, pm.njoints):
            b = 1 if i == 1 and floating else m.joint(pm.names[i]).bodyid
            worst = max(worst, float(np.abs(pd.oMi[i].act(pd.com[i]) - d.subtree_com[b]).max()))
    return worst
