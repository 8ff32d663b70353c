"""Any robot from a URDF: the observer terms through pinocchio (PyPI ``pin``, extra ``urdf``).

``URDFRobot`` is a :class:`RobotModel` over a pinocchio model (optionally reduced to chosen joints, the
others locked). Units: q rad (or m for prismatic joints), q̇ rad/s, τ N·m, M kg·m².

Two evaluation paths, checked against each other in the tests:

* **vectorised** (blocks of many samples): one pass over the kinematic tree per block, every quantity a
  NumPy array over the samples, in world coordinates (spatial vectors ``[linear; angular]`` about the
  world origin). With ``S_k`` the world axis of joint k, ``v_k`` the spatial velocity of body k, ``h_i`` the
  momentum of body i and ``H_k`` the momentum of the subtree of k:
  ``p_k = S_k·H_k``, ``(Cᵀq̇)_k = (v_k × S_k)·H_k`` (= ∂T/∂q_k, so Ṁ = C + Cᵀ), ``G_k = −S_k·W_k`` (W the
  subtree's gravity wrench), ``(Cq̇)_k = S_k·Σ_subtree(I a + v ×* I v)`` (RNEA at q̈ = 0), and
  ``M_jk = S_j·(I^c_k S_k)`` for j an ancestor of k (I^c the composite inertia).
* **pinocchio** (a few samples, e.g. live streaming, and any joint type): pinocchio's C++ ``crba``,
  ``computeCoriolisMatrix``, ``computeGeneralizedGravity`` and ``aba`` per sample.

Forward dynamics (the simulated arm) always uses pinocchio's ABA.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..errors import ParameterError, SampleError
from .base import Friction, RigidBodyModel
from .params import RobotParams

Backend = Literal["auto", "vectorised", "pinocchio"]

#: Below this many samples the per-sample pinocchio path is faster than the vectorised one.
SMALL_BLOCK = 48
#: Samples per internal block of the vectorised path (keeps the working set in cache, bounds memory).
BLOCK = 8192


def _pin() -> Any:
    try:
        import pinocchio
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ParameterError(
            "URDF robots need pinocchio: pip install 'fto-fmi[urdf]' (PyPI packages pin, example-robot-data)"
        ) from exc
    return pinocchio


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


@dataclass(frozen=True)
class _Joint:
    """One 1-DoF joint of the tree, constant data (in its parent joint's frame)."""

    name: str
    parent: int  # index into the joint list, -1 for the root
    kind: str  # "R" revolute, "C" continuous (revolute with nq = 2), "P" prismatic
    axis: np.ndarray  # joint axis in the joint frame
    rot: np.ndarray  # placement rotation in the parent frame
    trans: np.ndarray  # placement translation in the parent frame, m
    mass: float  # kg
    lever: np.ndarray  # centre of mass in the joint frame, m
    inertia: np.ndarray  # rotational inertia about the centre of mass, joint frame, kg·m²
    idx_q: int


def _joint_kind(jm: Any) -> tuple[str, np.ndarray] | None:
    """("R" revolute | "C" continuous | "P" prismatic, unit axis in the joint frame) of a 1-DoF joint, read
    from its motion subspace S (constant for these joints); None for any other joint (helical, mimic, …)."""
    if jm.nv != 1 or jm.nq not in (1, 2) or not jm.shortname().startswith(("JointModelR", "JointModelP")):
        return None
    jd = jm.createData()
    cfg = np.zeros(jm.nq)
    cfg[0] = 1.0 if jm.nq == 2 else 0.0  # (cos, sin) of angle 0 for a continuous joint
    jm.calc(jd, cfg)
    motion = np.asarray(jd.S, dtype=float).reshape(6)
    lin, ang = motion[:3], motion[3:]
    if np.allclose(lin, 0.0) and np.linalg.norm(ang) > 0:
        return ("C" if jm.nq == 2 else "R"), ang
    if np.allclose(ang, 0.0) and np.linalg.norm(lin) > 0 and jm.nq == 1:
        return "P", lin
    return None


def _chain(model: Any) -> list[_Joint] | None:
    """The tree as a list of 1-DoF joints, or None when a joint is not 1-DoF revolute/prismatic."""
    out: list[_Joint] = []
    for i in range(1, model.njoints):
        jm = model.joints[i]
        kind_axis = _joint_kind(jm)
        if kind_axis is None or jm.nv != 1:
            return None
        kind, axis = kind_axis
        pl, inert = model.jointPlacements[i], model.inertias[i]
        out.append(
            _Joint(
                model.names[i],
                int(model.parents[i]) - 1,
                kind,
                axis / np.linalg.norm(axis),
                np.array(pl.rotation),
                np.array(pl.translation),
                float(inert.mass),
                np.array(inert.lever),
                np.array(inert.inertia),
                int(jm.idx_q),
            )
        )
    return out


# Vectorised helpers. Layout is component-major: a vector over N samples is [3, N], a matrix [3, 3, N],
# so that every operation is an element-wise product of contiguous length-N rows.
def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b for [3, N] arrays (into preallocated rows: several times faster than building temporaries)."""
    n = np.broadcast_shapes(a.shape, b.shape)[1]
    out = np.empty((3, n))
    tmp = np.empty(n)
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        np.multiply(a[j], b[k], out=out[i])
        np.multiply(a[k], b[j], out=tmp)
        out[i] -= tmp
    return out


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a · b for [3, N] arrays → [N]."""
    return np.einsum("in,in->n", a, b)


def _mv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A x for A [3, 3, N], x [3, N]."""
    return np.einsum("ijn,jn->in", A, x)


def _mvc(A: np.ndarray, c: np.ndarray) -> np.ndarray:
    """A c for A [3, 3, N] and a constant vector c [3] → [3, N]."""
    return np.einsum("ijn,j->in", A, c)


def _mtv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Aᵀ x for A [3, 3, N], x [3, N]."""
    return np.einsum("jin,jn->in", A, x)


def _mm(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A B for A [3, 3, N] and B [3, 3, N]."""
    return np.einsum("ijn,jkn->ikn", A, B)


class _Vectorised:
    """The world-coordinate tree pass over a block of samples (see the module docstring)."""

    def __init__(self, joints: list[_Joint], gravity: np.ndarray) -> None:
        self.joints = joints
        self.gravity = gravity[:, None]
        # R_i = R_parent · (P + sin q · P[a]× + (1 − cos q) · P[a]×²), P the placement rotation
        self._k = [
            tuple(m[:, :, None] for m in (j.rot, j.rot @ _skew(j.axis), j.rot @ _skew(j.axis) @ _skew(j.axis)))
            for j in joints
        ]
        # I_c = Σ_k u_k u_kᵀ with u_k = √λ_k e_k (eigen-decomposition), so R I_c Rᵀ = Σ_k (R u_k)(R u_k)ᵀ
        self._u = []
        for j in joints:
            lam, vec = np.linalg.eigh(j.inertia)
            self._u.append([np.sqrt(lam[k]) * vec[:, k] for k in range(3) if lam[k] > 0])
        self.ancestors: list[list[int]] = []
        for i in range(len(joints)):
            chain = [i]
            while joints[chain[-1]].parent >= 0:
                chain.append(joints[chain[-1]].parent)
            self.ancestors.append(chain)

    def run(self, q: np.ndarray, qd: np.ndarray | None, want_cqd: bool, want_m: bool) -> dict[str, np.ndarray]:
        """Terms for q, q̇ given as [n, N] (joint-major); results [N, n] (M: [N, n, n]).
        With ``qd`` None only M is computed."""
        joints, n, N = self.joints, len(self.joints), q.shape[1]
        mass_only = qd is None
        if qd is None:
            qd = np.zeros_like(q)
        R: list[np.ndarray] = []
        S_lin: list[np.ndarray] = []
        S_ang: list[np.ndarray] = []
        V_lin: list[np.ndarray] = []
        V_ang: list[np.ndarray] = []
        C_w: list[np.ndarray] = []
        P: list[np.ndarray] = []
        for i, j in enumerate(joints):
            P0, P1, P2 = self._k[i]
            qi = q[i]
            if j.kind == "P":
                rel = np.broadcast_to(P0, (3, 3, N))
            else:
                rel = P0 + P1 * np.sin(qi) + P2 * (1.0 - np.cos(qi))
            if j.parent < 0:
                Ri = np.ascontiguousarray(rel)
                pp = np.broadcast_to(j.trans[:, None], (3, N))
                axis_w = np.broadcast_to((j.rot @ j.axis)[:, None], (3, N))
                v_lin = v_ang = np.zeros((3, N))
            else:
                Rp = R[j.parent]
                Ri = _mm(Rp, rel)
                pp = _mvc(Rp, j.trans) + P[j.parent]
                axis_w = _mvc(Rp, j.rot @ j.axis)
                v_lin, v_ang = V_lin[j.parent], V_ang[j.parent]
            if j.kind == "P":
                pi = pp + axis_w * qi
                s_lin, s_ang = np.array(axis_w), np.zeros((3, N))
            else:
                pi = np.array(pp)
                s_lin, s_ang = _cross(pi, axis_w), np.array(axis_w)
            R.append(Ri)
            P.append(pi)
            S_lin.append(s_lin)
            S_ang.append(s_ang)
            V_lin.append(v_lin + s_lin * qd[i])
            V_ang.append(v_ang + s_ang * qd[i])
            C_w.append(_mvc(Ri, j.lever) + pi)

        if mass_only:
            return {"M": self._mass(R, S_lin, S_ang, C_w)}

        def rot_inertia(i: int, x: np.ndarray) -> np.ndarray:
            """I_w x = R I_c Rᵀ x (rotational inertia about the centre of mass, world axes)."""
            return _mv(R[i], joints[i].inertia @ _mtv(R[i], x))

        # body momenta h = I v and gravity wrenches w = [m g; c × m g] about the world origin
        H_lin, H_ang, W_lin, W_ang = [], [], [], []
        for i, j in enumerate(joints):
            lin = j.mass * (V_lin[i] + _cross(V_ang[i], C_w[i]))
            H_lin.append(lin)
            H_ang.append(rot_inertia(i, V_ang[i]) + _cross(C_w[i], lin))
            f = j.mass * self.gravity
            W_lin.append(np.broadcast_to(f, (3, N)))
            W_ang.append(_cross(C_w[i], f))
        # Ṡ_k = v_k × S_k (motion cross product [ω × s_lin + v × s_ang; ω × s_ang])
        SD_lin = [_cross(V_ang[i], S_lin[i]) + _cross(V_lin[i], S_ang[i]) for i in range(n)]
        SD_ang = [_cross(V_ang[i], S_ang[i]) for i in range(n)]
        F_lin: list[np.ndarray] = []
        F_ang: list[np.ndarray] = []
        if want_cqd:
            A_lin: list[np.ndarray] = []
            A_ang: list[np.ndarray] = []
            for i, j in enumerate(joints):
                a_lin, a_ang = SD_lin[i] * qd[i], SD_ang[i] * qd[i]
                if j.parent >= 0:
                    a_lin = a_lin + A_lin[j.parent]
                    a_ang = a_ang + A_ang[j.parent]
                A_lin.append(a_lin)
                A_ang.append(a_ang)
                ia_lin = j.mass * (a_lin + _cross(a_ang, C_w[i]))
                ia_ang = rot_inertia(i, a_ang) + _cross(C_w[i], ia_lin)
                # force = I a + v ×* h, with v ×* h = [ω × h_lin; ω × h_ang + v × h_lin]
                F_lin.append(ia_lin + _cross(V_ang[i], H_lin[i]))
                F_ang.append(ia_ang + _cross(V_ang[i], H_ang[i]) + _cross(V_lin[i], H_lin[i]))
        # subtree sums, leaves first (pinocchio orders parents before children)
        for i in range(n - 1, -1, -1):
            par = joints[i].parent
            if par >= 0:
                H_lin[par] = H_lin[par] + H_lin[i]
                H_ang[par] = H_ang[par] + H_ang[i]
                W_lin[par] = W_lin[par] + W_lin[i]
                W_ang[par] = W_ang[par] + W_ang[i]
                if want_cqd:
                    F_lin[par] = F_lin[par] + F_lin[i]
                    F_ang[par] = F_ang[par] + F_ang[i]
        keys = ("p", "ctqd", "g", "cqd") if want_cqd else ("p", "ctqd", "g")
        rows = {k: np.empty((n, N)) for k in keys}  # joint-major, transposed once at the end
        for i in range(n):
            rows["p"][i] = _dot(S_lin[i], H_lin[i]) + _dot(S_ang[i], H_ang[i])
            rows["ctqd"][i] = _dot(SD_lin[i], H_lin[i]) + _dot(SD_ang[i], H_ang[i])
            rows["g"][i] = -(_dot(S_lin[i], W_lin[i]) + _dot(S_ang[i], W_ang[i]))
            if want_cqd:
                rows["cqd"][i] = _dot(S_lin[i], F_lin[i]) + _dot(S_ang[i], F_ang[i])
        out = {k: np.ascontiguousarray(v.T) for k, v in rows.items()}
        if want_m:
            out["M"] = self._mass(R, S_lin, S_ang, C_w)
        return out

    def _mass(
        self, R: list[np.ndarray], S_lin: list[np.ndarray], S_ang: list[np.ndarray], C_w: list[np.ndarray]
    ) -> np.ndarray:
        """M from composite inertias: (I^c S_k) for each k, dotted with the axes of k's ancestors."""
        joints, n, N = self.joints, len(self.joints), S_lin[0].shape[1]
        # composite body data: mass, first moment m·c, rotational inertia about the world origin
        mass = [j.mass for j in joints]
        mc = [j.mass * C_w[i] for i, j in enumerate(joints)]
        rot = []
        eye = np.eye(3)[:, :, None]
        for i, j in enumerate(joints):
            c = C_w[i]
            acc = j.mass * (_dot(c, c) * eye - c[:, None] * c[None, :])
            for u in self._u[i]:
                ru = _mvc(R[i], u)
                acc += ru[:, None] * ru[None, :]
            rot.append(acc)
        for i in range(n - 1, -1, -1):
            par = joints[i].parent
            if par >= 0:
                mass[par] = mass[par] + mass[i]
                mc[par] = mc[par] + mc[i]
                rot[par] = rot[par] + rot[i]
        M = np.zeros((n, n, N))
        for k in range(n):
            # f = I^c S_k: linear m s_lin − (m c) × s_ang, angular I_O s_ang + (m c) × s_lin
            f_lin = mass[k] * S_lin[k] - _cross(mc[k], S_ang[k])
            f_ang = _mv(rot[k], S_ang[k]) + _cross(mc[k], S_lin[k])
            for a in self.ancestors[k]:
                val = _dot(S_lin[a], f_lin) + _dot(S_ang[a], f_ang)
                M[a, k] = val
                M[k, a] = val
        return np.ascontiguousarray(M.transpose(2, 0, 1))


class URDFRobot(RigidBodyModel):
    """A :class:`RobotModel` over a pinocchio model built from a URDF.

    ``joints``: the joints to keep, by name (others are locked at ``locked_at``, default the neutral
    configuration; e.g. drop a gripper's fingers). ``params``: friction and motor data (TOML file, see
    :mod:`fto_fmi.robots.params`). ``backend``: ``"auto"`` (vectorised for blocks, pinocchio per sample for
    a few samples), ``"vectorised"`` or ``"pinocchio"``.
    """

    def __init__(
        self,
        full_model: Any,
        *,
        joints: Sequence[str] | None = None,
        params: RobotParams | None = None,
        locked_at: dict[str, float] | None = None,
        backend: Backend = "auto",
        name: str = "urdf",
        source: str = "<model>",
        urdf_text: str | None = None,
    ) -> None:
        pin = _pin()
        if backend not in ("auto", "vectorised", "pinocchio"):
            raise ParameterError(f"{name}: unknown backend {backend!r}; choose auto, vectorised or pinocchio")
        self.full_model = full_model
        self.name, self.source, self.urdf_text = name, source, urdf_text
        movable = [full_model.names[i] for i in range(1, full_model.njoints) if full_model.joints[i].nv > 0]
        keep = list(movable) if joints is None else [str(j) for j in joints]
        unknown = [j for j in keep if j not in movable]
        if unknown or len(set(keep)) != len(keep) or not keep:
            raise ParameterError(
                f"{source}: joints {unknown or keep} not usable (unknown, duplicate or none); "
                f"asked for {keep}, the URDF's movable joints are {movable}"
            )
        self.locked_joints = tuple(j for j in movable if j not in keep)
        q_ref = pin.neutral(full_model)
        for jname, value in (locked_at or {}).items():
            if jname not in self.locked_joints:
                raise ParameterError(
                    f"{source}: locked_at names {jname!r}, not a locked joint {list(self.locked_joints)}"
                )
            jid = full_model.getJointId(jname)
            q_ref[full_model.joints[jid].idx_q] = value
        if self.locked_joints:
            ids = [full_model.getJointId(j) for j in self.locked_joints]
            self.model = pin.buildReducedModel(full_model, ids, q_ref)
        else:
            self.model = full_model
        self.data = self.model.createData()
        self.joint_names = tuple(self.model.names[i] for i in range(1, self.model.njoints))
        for i in range(1, self.model.njoints):
            if self.model.joints[i].nv != 1:
                raise ParameterError(
                    f"{source}: joint {self.model.names[i]!r} ({self.model.joints[i].shortname()}) has "
                    f"{self.model.joints[i].nv} DoF; only 1-DoF joints are supported "
                    "(lock it with joints=...)"
                )
        chain = _chain(self.model)
        self._continuous = [i - 1 for i in range(1, self.model.njoints) if self.model.joints[i].nq == 2]
        self._vec = None if chain is None else _Vectorised(chain, np.array(self.model.gravity.linear))
        if backend == "vectorised" and self._vec is None:
            raise ParameterError(f"{source}: a joint type has no vectorised form; use backend='pinocchio'")
        self.backend = backend
        self.params = params or RobotParams()
        self.friction: Friction = self.params.friction(self.joint_names)
        #: joint torque per unit of the log's effort: 1, or k_t·N (N·m/A) when the effort is motor current
        self.effort_gain = (
            np.ones(self.n) if self.params.effort == "torque" else self.params.torque_per_amp(self.joint_names)
        )
        self._cache: tuple[np.ndarray, np.ndarray | None, bool, bool, dict[str, np.ndarray]] | None = None

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def from_file(cls, path: str | os.PathLike[str], **kwargs: Any) -> URDFRobot:
        """Load a URDF file (meshes are not needed: only the kinematic and inertial data are read)."""
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise ParameterError(f"{p}: cannot read URDF ({exc.strerror}); check the path") from exc
        kwargs.setdefault("name", p.stem)
        kwargs.setdefault("source", str(p))
        return cls.from_xml(text, **kwargs)

    @classmethod
    def from_xml(cls, text: str, **kwargs: Any) -> URDFRobot:
        """Load a URDF given as a string (e.g. a bag's ``/robot_description``)."""
        pin = _pin()
        source = kwargs.setdefault("source", "<urdf string>")
        try:
            model = pin.buildModelFromXML(text)
        except (RuntimeError, ValueError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ParameterError(f"{source}: not a usable URDF ({first}); check the robot description") from exc
        if model.nv == 0:
            raise ParameterError(f"{source}: the URDF has no movable joint")
        kwargs.setdefault("urdf_text", text)
        return cls(model, **kwargs)

    def with_joints(self, joints: Sequence[str]) -> URDFRobot:
        """The same robot reduced to ``joints`` (names of the full URDF's movable joints)."""
        return URDFRobot(
            self.full_model,
            joints=joints,
            params=self.params,
            backend=self.backend,
            name=self.name,
            source=self.source,
            urdf_text=self.urdf_text,
        )

    def check_log_joints(self, log_joints: Sequence[str]) -> None:
        """Every joint of this robot must be in the log, and every log joint in the URDF (locked joints such
        as a gripper's may be logged and are ignored); otherwise an error naming both lists."""
        full = [self.full_model.names[i] for i in range(1, self.full_model.njoints) if self.full_model.joints[i].nv > 0]
        missing = [j for j in self.joint_names if j not in log_joints]
        unknown = [j for j in log_joints if j not in full]
        if missing or unknown:
            parts = ([f"{missing} not in the log"] if missing else []) + (
                [f"{unknown} not in the URDF"] if unknown else []
            )
            raise SampleError(
                f"log joints {list(log_joints)} do not match robot {self.name!r} ({self.source}) joints "
                f"{list(self.joint_names)}: {'; '.join(parts)}; choose a matching --robot or --urdf"
            )

    # ------------------------------------------------------------------ evaluation
    def _config(self, q: np.ndarray) -> np.ndarray:
        """pinocchio configuration vector of one sample (continuous joints as cos, sin)."""
        if not self._continuous:
            return q
        cfg = np.empty(self.model.nq)
        for i in range(1, self.model.njoints):
            jm = self.model.joints[i]
            if jm.nq == 2:
                cfg[jm.idx_q], cfg[jm.idx_q + 1] = np.cos(q[i - 1]), np.sin(q[i - 1])
            else:
                cfg[jm.idx_q] = q[i - 1]
        return cfg

    def _use_vectorised(self, n_samples: int) -> bool:
        if self._vec is None or self.backend == "pinocchio":
            return False
        return self.backend == "vectorised" or n_samples >= SMALL_BLOCK

    def _flat(self, *arrays: np.ndarray) -> tuple[tuple[int, ...], list[np.ndarray]]:
        arrs = [np.asarray(a, dtype=float) for a in arrays]
        shape = np.broadcast_shapes(*(a.shape for a in arrs))
        if shape[-1:] != (self.n,):
            raise SampleError(
                f"{self.name}: expected arrays [..., {self.n}] (joints {list(self.joint_names)}), got shape {shape}"
            )
        return shape[:-1], [np.ascontiguousarray(np.broadcast_to(a, shape).reshape(-1, self.n)) for a in arrs]

    def _terms(self, q: np.ndarray, qd: np.ndarray | None, want_cqd: bool, want_m: bool) -> dict[str, np.ndarray]:
        """p, Cᵀq̇, G (and Cq̇, M) for flat [N, n] inputs; the last result is kept for the next call.
        ``qd`` None: M only."""
        c = self._cache
        if (
            c is not None
            and c[0].shape == q.shape
            and (c[2] or not want_cqd)
            and (c[3] or not want_m)
            and (c[1] is None) == (qd is None)
            and np.array_equal(c[0], q)
            and (qd is None or (c[1] is not None and np.array_equal(c[1], qd)))
        ):
            return c[4]
        if self._use_vectorised(q.shape[0]):
            assert self._vec is not None
            parts = [
                self._vec.run(
                    np.ascontiguousarray(q[s : s + BLOCK].T),
                    None if qd is None else np.ascontiguousarray(qd[s : s + BLOCK].T),
                    want_cqd,
                    want_m,
                )
                for s in range(0, q.shape[0], BLOCK)
            ]
            out = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]} if len(parts) > 1 else parts[0]
        else:
            out = self._terms_pinocchio(q, np.zeros_like(q) if qd is None else qd, want_cqd, want_m)
        self._cache = (q.copy(), None if qd is None else qd.copy(), want_cqd, want_m, out)
        return out

    def _terms_pinocchio(self, q: np.ndarray, qd: np.ndarray, want_cqd: bool, want_m: bool) -> dict[str, np.ndarray]:
        pin, model, data = _pin(), self.model, self.data
        N, n = q.shape
        p, ctqd, g = np.empty((N, n)), np.empty((N, n)), np.empty((N, n))
        cqd = np.empty((N, n)) if want_cqd else None
        m_all = np.empty((N, n, n)) if want_m else None
        for k in range(N):
            cfg, v = self._config(q[k]), qd[k]
            M = pin.crba(model, data, cfg)
            C = pin.computeCoriolisMatrix(model, data, cfg, v)
            g[k] = pin.computeGeneralizedGravity(model, data, cfg)
            p[k] = M @ v
            ctqd[k] = v @ C
            if cqd is not None:
                cqd[k] = C @ v
            if m_all is not None:
                m_all[k] = M
        out: dict[str, np.ndarray] = {"p": p, "ctqd": ctqd, "g": g}
        if cqd is not None:
            out["cqd"] = cqd
        if m_all is not None:
            out["M"] = m_all
        return out

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q), kg·m², shape [..., n, n]."""
        lead, (qf,) = self._flat(q)
        return self._terms(qf, None, False, True)["M"].reshape(lead + (self.n, self.n))

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, q̇) as pinocchio computes it (Ṁ = C + Cᵀ), kg·m²/s, shape [..., n, n]."""
        pin = _pin()
        lead, (qf, qdf) = self._flat(q, qd)
        out = np.empty((qf.shape[0], self.n, self.n))
        for k in range(qf.shape[0]):
            out[k] = pin.computeCoriolisMatrix(self.model, self.data, self._config(qf[k]), qdf[k])
        return out.reshape(lead + (self.n, self.n))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q), N·m, shape [..., n]."""
        lead, (qf,) = self._flat(q)
        return self._terms(qf, np.zeros_like(qf), False, False)["g"].reshape(lead + (self.n,))

    def momentum(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """p = M(q) q̇, N·m·s, shape [..., n]."""
        lead, (qf, qdf) = self._flat(q, qd)
        return self._terms(qf, qdf, False, False)["p"].reshape(lead + (self.n,))

    def coriolis_t_qd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Cᵀ(q, q̇) q̇, N·m, shape [..., n]."""
        lead, (qf, qdf) = self._flat(q, qd)
        return self._terms(qf, qdf, False, False)["ctqd"].reshape(lead + (self.n,))

    def coriolis_qd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, q̇) q̇, N·m, shape [..., n]."""
        lead, (qf, qdf) = self._flat(q, qd)
        return self._terms(qf, qdf, True, False)["cqd"].reshape(lead + (self.n,))

    def joint_torque(self, effort: np.ndarray) -> np.ndarray:
        """The log's effort as joint torque, N·m: unchanged, or ``k_t·N·i`` for motor current i (A) when
        the parameter file says ``effort = "current"``."""
        return np.asarray(effort, dtype=float) * self.effort_gain

    def tau_p(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """τ_p = τ + Cᵀq̇ − G − τ_f, N·m (one tree pass with :meth:`momentum` on the same samples).
        ``tau`` is the log's effort (see :meth:`joint_torque`)."""
        lead, (qf, qdf) = self._flat(q, qd)
        t = self._terms(qf, qdf, False, False)
        return self.joint_torque(tau) + (t["ctqd"] - t["g"]).reshape(lead + (self.n,)) - self.friction_torque(qd)

    def tau_a(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """τ_a = τ − Cq̇ − G − τ_f, N·m; ``tau`` is the log's effort (see :meth:`joint_torque`)."""
        lead, (qf, qdf) = self._flat(q, qd)
        t = self._terms(qf, qdf, True, False)
        return self.joint_torque(tau) - (t["cqd"] + t["g"]).reshape(lead + (self.n,)) - self.friction_torque(qd)

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ by pinocchio's ABA for total joint torque τ (N·m, include τ_d), friction subtracted; rad/s²."""
        pin = _pin()
        lead, (qf, qdf, tf) = self._flat(q, qd, tau)
        net = tf - self.friction.torque(qdf)
        out = np.empty_like(qf)
        for k in range(qf.shape[0]):
            out[k] = pin.aba(self.model, self.data, self._config(qf[k]), qdf[k], net[k])
        return out.reshape(lead + (self.n,))

    @property
    def link_names(self) -> tuple[str, ...]:
        """Names of the URDF links (pinocchio body frames) of the (reduced) model."""
        pin = _pin()
        return tuple(f.name for f in self.model.frames if f.type == pin.FrameType.BODY)

    def point_jacobian(self, q: np.ndarray, link: str, point: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
        """Linear Jacobian [3, n] (m/rad) of a point of ``link`` (offset in the link frame, m), world axes:
        a force F (N, world axes) on that point acts on the joints as ``J(q)ᵀ F`` (N·m). q [n] rad."""
        pin = _pin()
        if not self.model.existFrame(link):
            raise ParameterError(f"{self.name}: no link {link!r}; links are {list(self.link_names)}")
        fid = self.model.getFrameId(link)
        cfg = self._config(np.asarray(q, dtype=float))
        J = pin.computeFrameJacobian(self.model, self.data, cfg, fid, pin.LOCAL_WORLD_ALIGNED)
        offset = np.asarray(point, dtype=float)
        if not offset.any():
            return np.array(J[:3])
        R = pin.updateFramePlacement(self.model, self.data, fid).rotation
        # v_point = v_origin + ω × (R offset) = v_origin − [R offset]× ω
        return np.array(J[:3]) - _skew(R @ offset) @ np.array(J[3:])

    def describe(self) -> dict[str, object]:
        """Name, source, joints (kept and locked) and friction, JSON-ready."""
        return {
            "robot": self.name,
            "source": self.source,
            "joints": list(self.joint_names),
            "locked_joints": list(self.locked_joints),
            "fc": self.friction.fc.tolist(),
            "fv": self.friction.fv.tolist(),
            "params": self.params.source,
        }
