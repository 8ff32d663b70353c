"""Any robot from a URDF: the observer terms through pinocchio (PyPI ``pin``, extra ``urdf``).

``URDFRobot`` is a :class:`RobotModel` over a pinocchio model (optionally reduced to chosen joints, the
others locked). Units: q rad (or m for prismatic joints), q̇ rad/s, τ N·m, M kg·m².

Two evaluation paths, checked against each other in the tests (to 1e-10: Panda, UR5, a random 12-DOF
chain, a random tree, the planar arm):

* **C** (``backend="auto"`` or ``"c"``, every caller: batches, the live listener one sample at a time, the
  simulated arm): the URDF's joints and bodies exported once as tables (:func:`robot_tables`) and evaluated by
  the compiled core (``fmu/src/fto_rbd.c``, see :mod:`fto_fmi.rbd`): p, Cᵀq̇ and G in one O(n) pass out and
  back over the tree, Cq̇ + G by recursive Newton–Euler, M by composite rigid bodies, M⁻¹ and forward
  dynamics by Cholesky, collision Jacobians of the link frames. pinocchio only parses the URDF here.
* **pinocchio** (``backend="pinocchio"``, the oracle, and any joint type the tables lack): pinocchio's C++
  ``crba``, ``computeCoriolisMatrix``, ``computeGeneralizedGravity`` and ABA per sample.

The NumPy tree pass that was the batch path before the C terms (2.4–3× slower than them on the Panda) now
lives in ``tools/numpy_tree_pass.py`` for the benchmark only.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from ..errors import ParameterError, SampleError
from .base import Friction, RigidBodyModel
from .params import RobotParams

if TYPE_CHECKING:
    from ..observers.terms import Family

Backend = Literal["auto", "c", "pinocchio"]

#: The terms one momentum-family tree pass gives together.
MOMENTUM_KEYS = frozenset({"p", "ctqd", "g"})
#: Largest robot the C terms handle (FTO_MAX_JOINTS of fmu/src/fto_core.h).
C_MAX_JOINTS = 16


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


def robot_tables(model: Any, joints: list[_Joint], friction: Friction, effort_gain: np.ndarray) -> Any:
    """The C core's tables (:class:`fto_fmi.rbd.RobotTables`) of a pinocchio model whose joints are the
    1-DoF ``joints`` (from :func:`_chain`), with friction and effort gain; link frames (pinocchio BODY frames
    on a moving joint) for collision Jacobians."""
    from ..rbd import PRISMATIC, REVOLUTE, RobotTables

    pin = _pin()
    links: dict[str, tuple[int, np.ndarray, np.ndarray]] = {}
    for frame in model.frames:
        parent = int(frame.parentJoint if hasattr(frame, "parentJoint") else frame.parent)
        if frame.type == pin.FrameType.BODY and parent > 0:
            links[frame.name] = (parent - 1, np.array(frame.placement.rotation), np.array(frame.placement.translation))
    return RobotTables(
        joint_names=tuple(j.name for j in joints),
        parent=np.array([j.parent for j in joints], dtype=int),
        kind=np.array([PRISMATIC if j.kind == "P" else REVOLUTE for j in joints], dtype=int),
        axis=np.array([j.axis for j in joints]),
        rot=np.array([j.rot for j in joints]),
        trans=np.array([j.trans for j in joints]),
        mass=np.array([j.mass for j in joints]),
        com=np.array([j.lever for j in joints]),
        inertia=np.array([j.inertia for j in joints]),
        gravity=np.array(model.gravity.linear, dtype=float),
        fc=np.asarray(friction.fc, dtype=float),
        fv=np.asarray(friction.fv, dtype=float),
        effort_gain=np.asarray(effort_gain, dtype=float),
        links=links,
    )


class URDFRobot(RigidBodyModel):
    """A :class:`RobotModel` over a pinocchio model built from a URDF.

    ``joints``: the joints to keep, by name (others are locked at ``locked_at``, default the neutral
    configuration; e.g. drop a gripper's fingers). ``params``: friction and motor data (TOML file, see
    :mod:`fto_fmi.robots.params`). ``backend``: ``"auto"`` (the C terms when every joint is 1-DoF revolute or
    prismatic and there are at most 16, else pinocchio), ``"c"`` (the C terms or an error) or ``"pinocchio"``.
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
        if backend not in ("auto", "c", "pinocchio"):
            raise ParameterError(f"{name}: unknown backend {backend!r}; choose auto, c or pinocchio")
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
        self.chain = chain  #: the 1-DoF joints as constant data (None: a joint type the C terms lack)
        self.backend = backend
        self.params = params or RobotParams()
        self.friction: Friction = self.params.friction(self.joint_names)
        #: joint torque per unit of the log's effort: 1, or k_t·N (N·m/A) when the effort is motor current
        self.effort_gain = (
            np.ones(self.n) if self.params.effort == "torque" else self.params.torque_per_amp(self.joint_names)
        )
        self._cache: tuple[np.ndarray, np.ndarray | None, dict[str, np.ndarray]] | None = None
        #: the C terms (fto_rbd.c) over this robot's tables; None on the pinocchio path
        self._c: Any = None
        if backend in ("auto", "c") and chain is not None and self.n <= C_MAX_JOINTS:
            from ..rbd import CRobot

            self.tables = robot_tables(self.model, chain, self.friction, self.effort_gain)
            self._c = CRobot(self.tables)
        elif backend == "c":
            raise ParameterError(
                f"{source}: the C terms need 1-DoF revolute/prismatic joints and at most {C_MAX_JOINTS} of them "
                f"({self.n} here); use backend='pinocchio'"
            )

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def from_file(cls, path: str | os.PathLike[str], **kwargs: Any) -> URDFRobot:
        """Load a URDF file (meshes are not needed: only the kinematic and inertial data are read)."""
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise ParameterError(f"{p}: cannot read URDF ({exc.strerror}); check the path") from exc
        except UnicodeDecodeError as exc:
            raise ParameterError(f"{p}: not a URDF (not UTF-8 text at byte {exc.start}); give a .urdf XML file") \
                from None
        kwargs.setdefault("name", p.stem)
        kwargs.setdefault("source", str(p))
        return cls.from_xml(text, **kwargs)

    @classmethod
    def from_xml(cls, text: str, **kwargs: Any) -> URDFRobot:
        """Load a URDF given as a string (e.g. a bag's ``/robot_description``)."""
        pin = _pin()
        source = kwargs.setdefault("source", "<urdf string>")
        from ..capture import captured_stderr

        try:
            with captured_stderr() as said:  # urdfdom prints its complaints on fd 2: fold them into one line
                model = pin.buildModelFromXML(text)
        except (RuntimeError, ValueError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            printed = said.first_line()
            if printed:
                first = f"{first.rstrip('.')}: {printed.removeprefix('Error:').strip()}"
            raise ParameterError(
                f"{source}: not a usable URDF ({first}); fix the robot description or name the robot "
                "with --robot / --urdf"
            ) from exc
        if model.nv == 0:
            raise ParameterError(f"{source}: the URDF has no movable joint; name the robot with --robot / --urdf")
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

    def _flat(self, *arrays: np.ndarray) -> tuple[tuple[int, ...], list[np.ndarray]]:
        arrs = [np.asarray(a, dtype=float) for a in arrays]
        shape = np.broadcast_shapes(*(a.shape for a in arrs))
        if shape[-1:] != (self.n,):
            raise SampleError(
                f"{self.name}: expected arrays [..., {self.n}] (joints {list(self.joint_names)}), got shape {shape}"
            )
        return shape[:-1], [np.ascontiguousarray(np.broadcast_to(a, shape).reshape(-1, self.n)) for a in arrs]

    def _terms(self, q: np.ndarray, qd: np.ndarray | None, keys: frozenset[str]) -> dict[str, np.ndarray]:
        """The terms ``keys`` ⊆ {p, ctqd, g, nle, M} for flat [N, n] inputs (``qd`` None: M only).

        The last samples' terms are kept: a call on the same samples computes only what is missing (so
        ``momentum`` then ``tau_p`` is one tree pass). Callers return copies, so nobody alters the cache."""
        c = self._cache
        same = (
            c is not None
            and c[0].shape == q.shape
            and (c[1] is None) == (qd is None)
            and np.array_equal(c[0], q)
            and (qd is None or (c[1] is not None and np.array_equal(c[1], qd)))
        )
        have = c[2] if same and c is not None else {}
        missing = frozenset(keys) - set(have)
        if missing:
            if self._c is not None:
                new = self._c.raw(q, qd, sorted(missing))
            else:
                new = self._terms_pinocchio(q, np.zeros_like(q) if qd is None else qd, missing)
            have = {**have, **new}
            self._cache = (q.copy(), None if qd is None else qd.copy(), have)
        return have

    def _terms_pinocchio(self, q: np.ndarray, qd: np.ndarray, keys: frozenset[str]) -> dict[str, np.ndarray]:
        """The same terms by pinocchio's crba, computeCoriolisMatrix, computeGeneralizedGravity per sample."""
        pin, model, data = _pin(), self.model, self.data
        N, n = q.shape
        out = {k: np.empty((N, n, n) if k == "M" else (N, n)) for k in keys | ({"g"} if "nle" in keys else set())}
        need_m = bool(keys & {"M", "p"})
        need_c = bool(keys & {"ctqd", "nle"})
        for k in range(N):
            cfg, v = self._config(q[k]), qd[k]
            g = pin.computeGeneralizedGravity(model, data, cfg)
            if need_m:
                M = pin.crba(model, data, cfg)
                if "M" in out:
                    out["M"][k] = M
                if "p" in out:
                    out["p"][k] = M @ v
            if need_c:
                C = pin.computeCoriolisMatrix(model, data, cfg, v)
                if "ctqd" in out:
                    out["ctqd"][k] = v @ C
                if "nle" in out:
                    out["nle"][k] = C @ v + g
            if "g" in out:
                out["g"][k] = g
        return out

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q), kg·m², shape [..., n, n]."""
        lead, (qf,) = self._flat(q)
        return self._terms(qf, None, frozenset({"M"}))["M"].reshape(lead + (self.n, self.n)).copy()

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
        return self._terms(qf, np.zeros_like(qf), frozenset({"g"}))["g"].reshape(lead + (self.n,)).copy()

    def momentum(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """p = M(q) q̇, N·m·s, shape [..., n]."""
        lead, (qf, qdf) = self._flat(q, qd)
        return self._terms(qf, qdf, MOMENTUM_KEYS)["p"].reshape(lead + (self.n,)).copy()

    def coriolis_t_qd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Cᵀ(q, q̇) q̇, N·m, shape [..., n]."""
        lead, (qf, qdf) = self._flat(q, qd)
        return self._terms(qf, qdf, MOMENTUM_KEYS)["ctqd"].reshape(lead + (self.n,)).copy()

    def coriolis_qd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, q̇) q̇, N·m, shape [..., n]."""
        lead, (qf, qdf) = self._flat(q, qd)
        t = self._terms(qf, qdf, frozenset({"nle", "g"}))
        return (t["nle"] - t["g"]).reshape(lead + (self.n,))

    def joint_torque(self, effort: np.ndarray) -> np.ndarray:
        """The log's effort as joint torque, N·m: unchanged, or ``k_t·N·i`` for motor current i (A) when
        the parameter file says ``effort = "current"``."""
        return np.asarray(effort, dtype=float) * self.effort_gain

    def tau_p(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """τ_p = τ + Cᵀq̇ − G − τ_f, N·m (one tree pass with :meth:`momentum` on the same samples).
        ``tau`` is the log's effort (see :meth:`joint_torque`)."""
        lead, (qf, qdf) = self._flat(q, qd)
        t = self._terms(qf, qdf, MOMENTUM_KEYS)
        return self.joint_torque(tau) + (t["ctqd"] - t["g"]).reshape(lead + (self.n,)) - self.friction_torque(qd)

    def tau_a(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """τ_a = τ − Cq̇ − G − τ_f, N·m; ``tau`` is the log's effort (see :meth:`joint_torque`)."""
        lead, (qf, qdf) = self._flat(q, qd)
        t = self._terms(qf, qdf, frozenset({"nle"}))
        return self.joint_torque(tau) - t["nle"].reshape(lead + (self.n,)) - self.friction_torque(qd)

    def observer_terms(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                       families: Sequence[Family]) -> Any:
        """The observer terms (:class:`~fto_fmi.observers.ObserverTerms`) of ``families`` for [N, n] arrays
        (``tau`` the log's effort): one C call on the C backend, else the term methods."""
        if self._c is not None:
            lead, (qf, qdf, tf) = self._flat(q, qd, tau)
            return self._c.observer_terms(t, qf, qdf, tf, tuple(families))
        from ..observers.terms import terms_by_methods

        return terms_by_methods(self, t, q, qd, tau, families)

    def terms_row(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, families: int,
                  copy: bool = True) -> Any:
        """One sample's observer terms (``families``: bit mask, 1 momentum | 2 velocity) as an
        ObserverTerms row: one C call (C backend only; the live path). ``copy=False``: views of fixed
        buffers, valid until the next call."""
        if self._c is None:
            raise ParameterError(f"{self.name}: terms_row needs the C backend (backend='auto' or 'c')")
        return self._c.terms_row(t, q, qd, tau, families, copy)

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ = M⁻¹(τ − Cq̇ − G − τ_f) for total joint torque τ (N·m, include τ_d), friction subtracted;
        rad/s² (C backend: Cholesky solve in fto_rbd.c; otherwise pinocchio's ABA)."""
        lead, (qf, qdf, tf) = self._flat(q, qd, tau)
        if self._c is not None:
            return self._c.forward_dynamics(qf, qdf, tf).reshape(lead + (self.n,))  # type: ignore[no-any-return]
        pin = _pin()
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
        if self._c is not None and link in self.tables.links:
            return self._c.point_jacobian(q, link, point)  # type: ignore[no-any-return]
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
