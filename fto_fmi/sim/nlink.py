"""n-DOF simulated arm scenarios (any :class:`RobotModel`, e.g. a URDF robot): computed-torque tracking of
a quintic, collisions on chosen links (a force pulse through the link's Jacobian, ``τ_d = Jᵀ F``) and
joint-torque disturbances, payloads on links, seeded noise, ground truth. The plant is the C plant
(``fmu/src/fto_plant_n.c`` through :mod:`fto_fmi.robot_plant`, the Arm_<robot> FMU's model) on the robot's C
tables; :func:`fto_fmi.sim.arm.simulate` (``plant="python"``, on a pinocchio robot pinocchio's ABA) stays as
its test oracle. The C plant draws its noise from its own seeded generator (``fmu/src/fto_rng.c``), so one
seed gives the same record as the Arm_<robot> FMU, not the Python plant's (numpy's) noise.

``panda_collision``: the Franka Panda (preset ``panda``) moving from its ready pose, hit on ``panda_link5``
at 1.2 s and on ``panda_link3`` at 2.3 s.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import InitVar, asdict, dataclass, field
from typing import Any, Literal

import numpy as np

from ..errors import ParameterError
from ..robots.base import RobotModel
from .arm import Noise, SimRun, simulate
from .controller import PID
from .disturbances import Disturbances, Profile
from .trajectory import Quintic

Plant = Literal["c", "python"]


@dataclass(frozen=True)
class LinkCollision:
    """A collision on ``link``: a half-sine force pulse, peak ``force`` (N, world axes) at ``point`` (m, in
    the link frame) lasting ``width`` s from ``onset`` s, acting on every joint as ``J(q)ᵀ F(t)`` (N·m).

    ``robot`` must provide ``point_jacobian(q, link, point)`` (a URDF robot does)."""

    link: str
    force: tuple[float, float, float]
    onset: float
    width: float = 0.05
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    joint: int = -1
    robot: InitVar[Any] = None

    def __post_init__(self, robot: Any) -> None:
        if robot is None or not hasattr(robot, "point_jacobian"):
            raise ParameterError(
                f"collision on {self.link!r}: needs a robot with point_jacobian (a URDF robot)"
            )
        if not self.width > 0:
            raise ParameterError(f"collision on {self.link!r}: width must be > 0 s, got {self.width}")
        robot.point_jacobian(np.zeros(robot.n), self.link, self.point)  # fails early on an unknown link
        object.__setattr__(self, "_robot", robot)

    def shape(self, t: np.ndarray) -> np.ndarray:
        """Pulse shape in [0, 1] at times t (s)."""
        phase = (np.asarray(t, dtype=float) - self.onset) / self.width
        return np.where((phase >= 0) & (phase < 1), np.sin(np.pi * np.clip(phase, 0.0, 1.0)), 0.0)

    def value(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """τ_d = J(q)ᵀ F(t), N·m, shape [..., n] (the Jacobian is evaluated only where the pulse is on)."""
        robot = self._robot  # type: ignore[attr-defined]
        q = np.asarray(q, dtype=float)
        t_arr = np.broadcast_to(np.asarray(t, dtype=float), q.shape[:-1])
        s = self.shape(t_arr)
        out = np.zeros(q.shape)
        flat_q, flat_s, flat_out = q.reshape(-1, q.shape[-1]), s.reshape(-1), out.reshape(-1, q.shape[-1])
        force = np.asarray(self.force, dtype=float)
        for k in np.flatnonzero(flat_s):
            flat_out[k] = robot.point_jacobian(flat_q[k], self.link, self.point).T @ (flat_s[k] * force)
        return out

    def link_force(self) -> Any:
        """The C plant's form (:class:`fto_fmi.robot_plant.LinkForce`, a half-sine impulse)."""
        from ..robot_plant import LinkForce

        return LinkForce(self.link, self.force, self.onset, width=self.width, point=self.point)


def _gravity(robot: Any) -> np.ndarray:
    """The robot's gravity vector (m/s², base frame): its C tables', else its pinocchio model's."""
    tables = getattr(robot, "tables", None)
    if tables is not None:
        return np.asarray(tables.gravity, dtype=float)
    return np.array(robot.model.gravity.linear, dtype=float)


@dataclass(frozen=True)
class LinkPayload:
    """A payload of ``mass`` kg held at ``point`` (m, link frame) of ``link`` for start <= t < end (s): its
    weight F = m·g (world axes) acts on every joint as ``J(q)ᵀ F`` (N·m). Quasi-static: the payload's inertia
    is not modelled. ``robot`` must provide ``point_jacobian`` (a URDF robot does)."""

    link: str
    mass: float
    start: float
    end: float = np.inf
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    joint: int = -1
    robot: InitVar[Any] = None

    def __post_init__(self, robot: Any) -> None:
        if robot is None or not hasattr(robot, "point_jacobian"):
            raise ParameterError(f"payload on {self.link!r}: needs a robot with point_jacobian (a URDF robot)")
        if not (np.isfinite(self.mass) and self.mass >= 0):
            raise ParameterError(f"payload on {self.link!r}: mass must be finite and >= 0 kg, got {self.mass}")
        robot.point_jacobian(np.zeros(robot.n), self.link, self.point)  # fails early on an unknown link
        object.__setattr__(self, "_robot", robot)
        object.__setattr__(self, "_weight", self.mass * _gravity(robot))

    def value(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """τ_d = J(q)ᵀ m g while held, N·m, shape [..., n]."""
        robot = self._robot  # type: ignore[attr-defined]
        q = np.asarray(q, dtype=float)
        t_arr = np.broadcast_to(np.asarray(t, dtype=float), q.shape[:-1])
        on = ((t_arr >= self.start) & (t_arr < self.end)).reshape(-1)
        out = np.zeros(q.shape)
        flat_q, flat_out = q.reshape(-1, q.shape[-1]), out.reshape(-1, q.shape[-1])
        for k in np.flatnonzero(on):
            flat_out[k] = robot.point_jacobian(flat_q[k], self.link, self.point).T @ self._weight  # type: ignore[attr-defined]
        return out

    def link_force(self) -> Any:
        """The C plant's form (:class:`fto_fmi.robot_plant.LinkForce`, a step of the weight)."""
        from ..robot_plant import LinkForce

        w = self._weight  # type: ignore[attr-defined]
        return LinkForce(self.link, (float(w[0]), float(w[1]), float(w[2])), self.start, end=self.end,
                         point=self.point)


class _TablesRobot:
    """A robot known by its C tables only (:class:`fto_fmi.rbd.RobotTables`): joint names, joint count and
    the link Jacobians of the C terms — what the C plant and the link forces need."""

    def __init__(self, tables: Any) -> None:
        from ..rbd import CRobot

        self.tables = tables
        self.joint_names: tuple[str, ...] = tuple(tables.joint_names)
        self.n = len(self.joint_names)
        self._c = CRobot(tables)

    def point_jacobian(self, q: np.ndarray, link: str, point: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
        """Linear Jacobian [3, n] (m/rad) of a point (m, link frame) of ``link``, world axes."""
        return self._c.point_jacobian(q, link, point)  # type: ignore[no-any-return]


@dataclass
class ComputedTorque:
    """``τ = M(q) (q̈_ff + Kp e + Kd ė) + C(q, q̇) q̇ + G(q) + τ_f(q̇)`` on the measured state, per joint gains
    Kp = w² (1/s²), Kd = 2ζw (1/s). The feed-forward q̈_ff is the backward difference of the reference
    velocity over the sample (the simulated arm passes q_ref, q̇_ref), so the loop needs no model of time."""

    w: float = 25.0
    zeta: float = 1.0
    _qd_ref_prev: np.ndarray | None = field(default=None, init=False, repr=False)

    def reset(self) -> None:
        """Forget the previous reference velocity."""
        self._qd_ref_prev = None

    def __call__(
        self,
        q_ref: np.ndarray,
        qd_ref: np.ndarray,
        q: np.ndarray,
        qd: np.ndarray,
        dt: float,
        robot: RobotModel | None = None,
    ) -> np.ndarray:
        """Joint torque (N·m) for this sample."""
        if robot is None:
            raise ParameterError("computed torque needs the robot model")
        qdd_ff = np.zeros_like(qd_ref) if self._qd_ref_prev is None else (qd_ref - self._qd_ref_prev) / dt
        self._qd_ref_prev = np.array(qd_ref, dtype=float)
        a = qdd_ff + self.w**2 * (q_ref - q) + 2 * self.zeta * self.w * (qd_ref - qd)
        return (
            robot.mass_matrix(q) @ a + robot.coriolis_qd(q, qd) + robot.gravity(q) + robot.friction_torque(qd)
        )

    def describe(self) -> dict[str, object]:
        """Gains as JSON-ready data."""
        return {"controller": "computed_torque", "w": self.w, "zeta": self.zeta}


@dataclass(frozen=True)
class NLinkScenario:
    """A simulated study on an n-joint robot: motion, controller bandwidth, noise, disturbances."""

    name: str
    robot: Callable[[], RobotModel]
    q_start: tuple[float, ...]
    q_end: tuple[float, ...]
    move_time: float = 2.0  #: s
    duration: float = 3.0  #: s
    dt: float = 1e-3  #: s
    plant_substeps: int = 2
    bandwidth: float = 25.0  #: computed-torque w (or the PID's bandwidth), rad/s
    controller: Literal["computed_torque", "pid"] = "computed_torque"  #: PID: with gravity compensation
    noise: Noise = Noise(q_var=1e-12, tau_var=0.01)  #: encoder σ 1 µrad, torque σ 0.1 N·m
    #: profiles taking the built robot: (robot) -> Profile (collisions need the robot's Jacobian)
    disturbances: tuple[Callable[[RobotModel], Profile | LinkCollision | LinkPayload], ...] = ()
    #: the robot's C tables without building the robot (a preset's shipped tables, :mod:`fto_fmi.robots.
    #: shipped`): the C plant then starts without pinocchio; None: the tables of ``robot()``
    tables: Callable[[], Any] | None = None

    def run(self, seed: int | None = 0, robot: RobotModel | None = None, plant: Plant = "c") -> SimRun:
        """Simulate with noise seed ``seed`` (on ``robot``, default a fresh one from the factory) on the C
        plant (``plant="c"``, the robot's C tables) or the Python oracle (``"python"``; numpy's noise)."""
        robot = robot or self.robot()
        if len(self.q_start) != robot.n or len(self.q_end) != robot.n:
            raise ParameterError(
                f"scenario {self.name}: poses have {len(self.q_start)}/{len(self.q_end)} "
                f"values, the robot {list(robot.joint_names)} has {robot.n} joints"
            )
        profiles: Sequence[Any] = [make(robot) for make in self.disturbances]
        source = f"scenario:{self.name}:seed{seed}"
        if plant == "python":
            return self._run_python(robot, profiles, seed, source)
        if plant != "c":
            raise ParameterError(f"scenario {self.name}: plant must be 'c' or 'python', got {plant!r}")
        from ..robot_plant import simulate_robot_c

        tables, params = self.c_plant(robot, profiles, seed)
        return simulate_robot_c(tables, params, int(round(self.duration / self.dt)) + 1, source=source)

    def c_plant(self, robot: RobotModel, profiles: Sequence[Any], seed: int | None) -> tuple[Any, Any]:
        """The robot's C tables and the C plant's checked parameters of this scenario (``profiles``: its
        disturbances made on ``robot``; seed None: a fresh one)."""
        tables = getattr(robot, "tables", None)
        if tables is None:
            raise ParameterError(f"scenario {self.name}: the C plant needs the robot's C tables (a URDF robot on "
                                 "backend 'auto' or 'c' with 1-DoF joints); use plant='python'")
        from ..robot_plant import COMPUTED_TORQUE, PID, plant_params

        forces = [p.link_force() for p in profiles if isinstance(p, LinkCollision | LinkPayload)]
        joint_profiles = [p for p in profiles if not isinstance(p, LinkCollision | LinkPayload)]
        Disturbances(robot.n, joint_profiles)  # the joint check and its message
        if seed is None:
            seed = int(np.random.default_rng().integers(0, 2**63))  # a fresh seed, as numpy's None
        params = plant_params(
            tables, q_start=self.q_start, q_end=self.q_end, move_time=self.move_time, dt=self.dt,
            substeps=self.plant_substeps, control=PID if self.controller == "pid" else COMPUTED_TORQUE,
            bandwidth=self.bandwidth, gravity_compensation=self.controller == "pid", profiles=joint_profiles,
            forces=forces, q_var=self.noise.q_var, qd_var=self.noise.qd_var, tau_var=self.noise.tau_var,
            velocity_sensor=self.noise.velocity == "sensor", seed=seed,
        )
        return tables, params

    def stepped(self, seed: int | None = 0) -> Any:
        """The scenario's C plant one sample at a time (:class:`~fto_fmi.robot_plant.SteppedRobotPlant`:
        sample k equals sample k of :meth:`run` with the same seed), on a fresh robot."""
        from ..robot_plant import SteppedRobotPlant

        robot = self._tables_robot()
        _, params = self.c_plant(robot, [make(robot) for make in self.disturbances], seed)
        return SteppedRobotPlant(params)

    def _tables_robot(self) -> Any:
        """What the C plant needs of the robot (its tables, joint count, link Jacobians): the C terms over
        :attr:`tables` when given (no pinocchio), else a fresh robot from the factory."""
        if self.tables is None:
            return self.robot()
        return _TablesRobot(self.tables())

    def _controller(self, robot: RobotModel) -> ComputedTorque | PID:
        if self.controller == "pid":
            return PID.from_bandwidth(robot, np.asarray(self.q_start), self.bandwidth, gravity_compensation=True)
        if self.controller != "computed_torque":
            raise ParameterError(f"scenario {self.name}: controller must be 'computed_torque' or 'pid', got "
                                 f"{self.controller!r}")
        return ComputedTorque(self.bandwidth)

    def _run_python(self, robot: RobotModel, profiles: Sequence[Any], seed: int | None, source: str) -> SimRun:
        """The Python plant (the C plant's test oracle)."""
        return simulate(
            robot,
            duration=self.duration,
            dt=self.dt,
            q0=np.asarray(self.q_start),
            reference=Quintic(self.q_start, self.q_end, self.move_time),
            controller=self._controller(robot),  # type: ignore[arg-type]
            disturbances=Disturbances(robot.n, profiles),
            noise=self.noise,
            plant_substeps=self.plant_substeps,
            seed=seed,
            source=source,
        )

    def to_dict(self, robot: RobotModel | None = None) -> dict[str, object]:
        """Every parameter as JSON-ready data."""
        robot = robot or self.robot()
        dist = []
        for make in self.disturbances:
            prof = make(robot)
            d: dict[str, object] = {"kind": type(prof).__name__}
            d.update(
                {
                    k: (list(v) if isinstance(v, tuple) else v)
                    for k, v in asdict(prof).items()  # type: ignore[call-overload]
                    if not callable(v)
                }
            )
            dist.append(d)
        return {
            "name": self.name,
            "joints": list(robot.joint_names),
            "q_start": list(self.q_start),
            "q_end": list(self.q_end),
            "move_time": self.move_time,
            "duration": self.duration,
            "dt": self.dt,
            "plant_substeps": self.plant_substeps,
            "controller": (ComputedTorque(self.bandwidth).describe() if self.controller == "computed_torque"
                           else {"controller": "pid", "bandwidth": self.bandwidth, "gravity_compensation": True}),
            "noise": asdict(self.noise),
            "disturbances": dist,
        }


#: The Panda's "ready" pose, rad.
PANDA_READY = (0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4)
#: The scenario's move from the ready pose, rad per joint.
PANDA_MOVE = (0.6, 0.3, -0.4, 0.5, 0.4, -0.3, 0.5)


def _panda() -> RobotModel:
    from ..robots.presets import load_preset

    return load_preset("panda")  # type: ignore[no-any-return]


def _panda_tables() -> Any:
    from ..robots.shipped import shipped_tables

    return shipped_tables("panda")


def panda_collision_scenario() -> NLinkScenario:
    """The Panda's 7 joints moving 2 s from the ready pose; collisions on link 5 (1.2 s, 40 N peak) and
    link 3 (2.3 s, 30 N peak), 50 ms half-sine pulses; encoder noise 1e-6 rad, torque noise 0.1 N·m."""
    q_end = tuple(float(a + b) for a, b in zip(PANDA_READY, PANDA_MOVE, strict=True))
    return NLinkScenario(
        name="panda_collision",
        robot=_panda,
        tables=_panda_tables,
        q_start=tuple(float(x) for x in PANDA_READY),
        q_end=q_end,
        disturbances=(
            lambda r: LinkCollision("panda_link5", (-30.0, 20.0, 20.0), onset=1.2, robot=r),
            lambda r: LinkCollision(
                "panda_link3", (0.0, -30.0, 0.0), onset=2.3, point=(0.0, 0.0, 0.1), robot=r
            ),
        ),
    )


NLINK_SCENARIOS: dict[str, Callable[[], NLinkScenario]] = {"panda_collision": panda_collision_scenario}


def robot_scenario(robot_name: str, robot: RobotModel) -> NLinkScenario:
    """The scenario an ``Arm_<robot>`` FMU starts with (its parameters' start values).

    The Panda: :func:`panda_collision_scenario`. Any other robot with C tables: from rest at q = 0 a 2 s move
    of +0.3 rad (m) on every joint, 3 s in all, a 50 ms collision of 30 N peak (world −z, with 20 N along x)
    at 1.2 s on the link of joint ⌈n/2⌉ (the first link frame attached to that joint's body) and, at 2.3 s,
    one on the link of the last joint; noise as the Panda's."""
    if robot_name.strip().lower() == "panda":
        return panda_collision_scenario()
    tables = getattr(robot, "tables", None)
    if tables is None:
        raise ParameterError(f"{robot_name}: the robot has no C tables; no plant scenario for it")
    n = robot.n

    def link_of(body: int) -> str:
        return next(name for name, (b, _, _) in tables.links.items() if b == body)

    first, last = link_of((n + 1) // 2 - 1), link_of(n - 1)
    return NLinkScenario(
        name=f"{robot_name}_collision",
        robot=lambda: robot,
        q_start=(0.0,) * n,
        q_end=(0.3,) * n,
        disturbances=(
            lambda r: LinkCollision(first, (20.0, 0.0, -30.0), onset=1.2, robot=r),
            lambda r: LinkCollision(last, (20.0, 0.0, -30.0), onset=2.3, robot=r),
        ),
    )
