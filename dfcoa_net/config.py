"""Every configuration model of dfcoa-net (files are read and validated by ``dfcoa_net.loader``).

All models forbid unknown fields (``extra="forbid"``) and are frozen, so a typo in a scenario file
is an error naming the file, the field and the reason, never a silently ignored setting. Paper
values (Tables 2-4, Algorithm 3) are the defaults where the paper gives one; anything else is a
documented engineering choice. Behaviour comes from these objects only: no module-level tunables.
"""

from __future__ import annotations

import math
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

PosFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]


def check_endpoint(e: str) -> str:
    """A Zenoh locator, PROTOCOL/ADDRESS; ValueError with the reason otherwise."""
    proto, _, addr = e.partition("/")
    if not (proto.isalnum() or "-" in proto) or not addr or " " in e:
        raise ValueError(f"{e!r} is not PROTOCOL/ADDRESS (e.g. tcp/127.0.0.1:7447)")
    return e


Endpoint = Annotated[str, AfterValidator(check_endpoint)]  # a Zenoh locator
Prob = Annotated[float, Field(ge=0, le=1)]
# a disturbance of more than this is no disturbance of a ground robot any more
Speed = Annotated[float, Field(ge=-10, le=10)]  # m/s
TurnRate = Annotated[float, Field(ge=-10, le=10)]  # rad/s


class Mode(StrEnum):
    """How a networked run keeps time (docs/design.md section 3): ``lockstep`` waits for every
    answer and reproduces ``simulate`` exactly; ``realtime`` ticks on the wall clock."""

    lockstep = "lockstep"
    realtime = "realtime"


class ConfigError(ValueError):
    """A bad configuration: ``str(err)`` reads ``FILE: FIELD: REASON`` (one line per problem)."""


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# --------------------------------------------------------------------------- world and robot
class MapConfig(Strict):
    """Where the occupancy grid comes from. Paths are relative to the scenario file."""

    source: Literal["shapes", "ros", "movingai"] = "shapes"
    path: str | None = None
    width_m: PosFloat = 35.0
    height_m: PosFloat = 35.0
    resolution_m: PosFloat = 0.1
    cell_m: PosFloat = 1.0  # MovingAI cell size in metres
    border_m: NonNegFloat = 0.2  # walls drawn inside the map edge (shapes only)
    rects: list[tuple[Finite, Finite, Finite, Finite]] = []  # x0, y0, x1, y1
    circles: list[tuple[Finite, Finite, PosFloat]] = []  # cx, cy, r
    polygons: list[list[tuple[Finite, Finite]]] = []
    # a grid costs about 30 bytes a cell in every process (occupancy, distance fields, MCL's
    # likelihood table): 16 M cells (400 x 400 m at 0.1 m) is about 0.5 GB per process
    max_cells: Annotated[int, Field(ge=1, le=100_000_000)] = 16_000_000

    @model_validator(mode="after")
    def _needs_path(self) -> MapConfig:
        if self.source != "shapes" and not self.path:
            raise ValueError(f"source '{self.source}' needs 'path'")
        cells = math.ceil(self.width_m / self.resolution_m) * math.ceil(
            self.height_m / self.resolution_m)
        if self.source == "shapes" and cells > self.max_cells:
            raise ValueError(f"{self.width_m:g} x {self.height_m:g} m at {self.resolution_m:g} m "
                             f"is {cells:.3g} cells, over max_cells = {self.max_cells}")
        return self


class RobotConfig(Strict):
    """Differential-drive body (paper Eq. 1-2). ``track_width_m`` is b, not the offset d."""

    body_radius_m: PosFloat = 0.25
    wheel_radius_m: PosFloat = 0.05
    track_width_m: PosFloat = 0.35
    max_wheel_speed_radps: PosFloat = 30.0  # 1.5 m/s at r = 0.05 (paper Fig. 17 peak)
    # realism (design 4): how fast the motion may change; None: the paper's ideal robot
    max_accel_mps2: PosFloat | None = None
    max_angular_accel_radps2: PosFloat | None = None


class LidarConfig(Strict):
    """The simulated 2-D LiDAR (docs/design.md section 4): beams over the field of view, range
    limits, Gaussian range noise and dropout."""

    num_beams: Annotated[int, Field(ge=8, le=4096)] = 360
    fov_rad: Annotated[float, Field(gt=0, le=2 * math.pi)] = 2 * math.pi
    range_min_m: NonNegFloat = 0.12
    range_max_m: PosFloat = 10.0
    noise_std_m: NonNegFloat = 0.01
    # realism: std = noise_std_m + noise_per_m * r; a beam may report no return though it hit
    noise_per_m: NonNegFloat = 0.0
    dropout_prob: Prob = 0.0
    no_return_prob: Prob = 0.0

    @model_validator(mode="after")
    def _ranges(self) -> LidarConfig:
        if self.range_min_m >= self.range_max_m:
            raise ValueError("range_min_m must be below range_max_m")
        return self


class OdometryConfig(Strict):
    """Encoder noise per wheel increment: std = frac * |dphi| + abs (rad)."""

    wheel_noise_frac: NonNegFloat = 0.02
    wheel_noise_abs_rad: NonNegFloat = 0.0005
    # realism: the odometry's wheel radius and track width off by these fractions; slip: the
    # wheels turn more than the robot moves, by a factor 1 + |N(0, slip_frac)|
    wheel_radius_error_frac: Annotated[float, Field(ge=-0.5, le=0.5)] = 0.0
    track_width_error_frac: Annotated[float, Field(ge=-0.5, le=0.5)] = 0.0
    slip_frac: Annotated[float, Field(ge=0.0, le=0.5)] = 0.0


class DisturbanceConfig(Strict):
    """Exogenous twist added to a UGV's commanded motion over [t_start_s, t_end_s)."""

    agent: Annotated[int, Field(ge=1)]
    t_start_s: NonNegFloat = 0.0
    t_end_s: PosFloat = 18.0
    v_mps: Speed = 0.0
    w_radps: TurnRate = 0.0
    kind: Literal["constant", "sine", "decaying_sine"] = "constant"
    period_s: PosFloat = 6.0
    decay_s: PosFloat = 5.0  # decaying_sine: amplitude * exp(-(t - t_start_s) / decay_s)

    @model_validator(mode="after")
    def _window(self) -> DisturbanceConfig:
        if self.t_end_s <= self.t_start_s:
            raise ValueError("t_end_s must be after t_start_s")
        return self


class ObstacleConfig(Strict):
    """An obstacle in the world and in no map (docs/design.md section 4): a disk that walks
    ``waypoints`` at ``speed_mps`` from ``start_s`` (back and forth, or round a loop); one
    waypoint is an unmapped static obstacle (a map that does not match the world)."""

    radius_m: Annotated[float, Field(gt=0, le=5)] = 0.3
    waypoints: Annotated[list[tuple[Finite, Finite]], Field(min_length=1, max_length=64)]
    speed_mps: Annotated[float, Field(ge=0, le=5)] = 0.5
    start_s: NonNegFloat = 0.0
    path: Literal["bounce", "loop"] = "bounce"
    keep_clear_m: NonNegFloat = 0.3  # it waits rather than come this close to a robot's body


# --------------------------------------------------------------------------- leader and planning
class PlannerConfig(Strict):
    """Improved A* (paper Eq. 12-13; docs/design.md section 5).

    f = g + h * (1 - (alpha/c2) * (R - r)/R) + o, o = (beta/c1) * sum_k 1/max(dist_k, eps).
    ``alpha`` is signed: a negative value raises the heuristic weight above 1 (fewer expansions).
    ``weight_from`` picks the reference of r in the weight: ``"goal"`` is docs/design.md's literal
    r(n) = |n - goal| (the weight ramps towards the goal); ``"start"`` measures r from the start,
    r(n) = |n - start|, which is Pohl's (1973) dynamic weighting (weight 1 - alpha/c2 at the
    start, relaxing to 1 at distance R from it).

    Defaults (measured by ``dfcoa-net bench plan``, means over the six MovingAI maps): the
    goal-referenced form with alpha = -0.5 gives 0.85x classic's nodes and 0.88x its kernel
    time; the start-referenced form 0.48x and 0.63x with paths 3% shorter, so that is the
    default. beta = 0: the obstacle term adds nodes (it is a clearance control, and the
    leader's inflation already gives the clearance).
    """

    method: Literal["classic", "improved"] = "improved"
    alpha: Finite = -0.5
    weight_from: Literal["goal", "start"] = "start"
    c2: PosFloat = 1.0
    beta: NonNegFloat = 0.0
    c1: PosFloat = 1.0
    influence_radius_m: NonNegFloat = 2.0
    eps_m: PosFloat = 0.1
    penalty_in_g: bool = False
    los_early_exit: bool = True
    shorten: bool = True


class LeaderConfig(Strict):
    """The virtual leader (docs/design.md section 5; paper Tables 3-4): pure pursuit along the
    improved-A* plan on the map inflated by ``plan_inflation_m``."""

    desired_speed_mps: PosFloat = 0.3
    lookahead_m: PosFloat = 0.9
    max_angular_speed_radps: PosFloat = 1.5
    goal_radius_m: PosFloat = 0.5
    plan_inflation_m: NonNegFloat = 1.3
    # planning for the fleet: where no path has room for the formation, the room one robot
    # needs (the formation squeezes, or files through); None: no second try
    plan_fallback_inflation_m: NonNegFloat | None = 0.45
    plan_resolution_m: PosFloat = 0.1
    planner: PlannerConfig = PlannerConfig()
    # a patrol (docs/design.md section 12): from ``start`` through these points, each leg
    # planned with improved A*; ``loop``: then round the cycle again, forever (no goal)
    waypoints: list[tuple[Finite, Finite]] = []
    loop: bool = False
    # the map's bundled patrol cycle, used by ``dfcoa-net soak`` when ``waypoints`` is empty
    patrol: list[tuple[Finite, Finite]] = []
    # a looping patrol turns gently: a slot d = 1.4 m from the VL moves at v (1 + d / R), which
    # the agents' 0.6 m/s reach only for R >= d, i.e. omega <= v / d ~ 0.2 rad/s at 0.3 m/s.
    # Measured on scenario 1's patrol (in-process, 700 s): 1.5 rad/s and 0.9 m gave 90 %
    # stability, 0.2 rad/s and 1.5 m 100 % (docs/design.md section 12)
    patrol_lookahead_m: PosFloat = 1.5
    patrol_max_angular_speed_radps: PosFloat = 0.2

    @model_validator(mode="after")
    def _loop_needs_points(self) -> LeaderConfig:
        if self.loop and len(self.waypoints) < 2:
            raise ValueError("leader.loop needs at least 2 leader.waypoints (the cycle)")
        return self


# --------------------------------------------------------------------------- agent
class FormationConfig(Strict):
    """Slot layout in the VL frame (paper Eq. 3-5). ``rectangle`` is the paper's shape."""

    shape: Literal["rectangle", "line", "column", "wedge", "diamond", "circle", "grid"] = (
        "rectangle")
    n_agents: Annotated[int, Field(ge=1, le=256)] = 4
    width_m: PosFloat = 2.0  # lateral extent of the rectangle (w)
    length_m: PosFloat = 2.0  # longitudinal extent of the rectangle (l)
    spacing_m: PosFloat = 1.5  # neighbour spacing for the other shapes
    # lateral slot squeezing in narrow gaps (dfcoa_net.control.squeeze); horizon 0 disables it
    squeeze_horizon_s: NonNegFloat = 3.0
    squeeze_samples: Annotated[int, Field(ge=1, le=64)] = 7
    squeeze_margin_m: NonNegFloat = 0.3
    squeeze_min_factor: Annotated[float, Field(ge=0, le=1)] = 0.3
    squeeze_steps: Annotated[int, Field(ge=2, le=64)] = 15
    # the leader scales the formation across its path, or files it into a column, where the
    adapt: bool = False  # space ahead cannot hold it (leader/shaper.py); off: the paper
    adapt_margin_m: NonNegFloat = 0.3  # kept clear beside the outer bodies
    adapt_lookahead_m: NonNegFloat = 2.0  # looked ahead of the formation's front
    adapt_rate_per_s: PosFloat = 0.4  # how fast scale and column change
    adapt_column_below: Annotated[float, Field(ge=0, le=1)] = 0.4  # a scale under this: column


class ControllerConfig(Strict):
    """Corrected formation law (docs/design.md section 6; paper Eq. 15-28, Table 3-4).
    ``law = "paper"``: the law as the paper prints it, the tracking point (not the robot's
    centre) driven onto the slot, so every robot rides d behind its slot."""

    law: Literal["corrected", "paper"] = "corrected"
    k1: PosFloat = 2.8
    k2: PosFloat = 0.7
    tracking_offset_m: PosFloat = 0.98  # the paper's d in Eq. (15)
    max_speed_mps: PosFloat = 0.6
    max_angular_speed_radps: PosFloat = 1.5
    allow_reverse: bool = False
    max_decel_mps2: PosFloat = 0.6  # braking to rest in no_leader / lost
    # recovery (Nav2's back-up-and-spin): an agent held in avoid or safe_stop, at least
    # recovery_error_m off its slot and moving under 0.05 m/s for recovery_after_s, backs up
    # for recovery_backup_s at recovery_speed_mps, then turns toward its slot as long again;
    # None: never (the paper)
    recovery_after_s: PosFloat | None = None
    recovery_error_m: PosFloat = 0.5
    recovery_backup_s: PosFloat = 1.5
    recovery_speed_mps: PosFloat = 0.15
    # "plan" (control/detour.py): first plan a way round on the agent's own map and follow it,
    # detour_lookahead_m ahead, replanned every detour_replan_s; back up only without a path
    recovery: Literal["backup", "plan"] = "backup"
    detour_replan_s: PosFloat = 1.0
    detour_lookahead_m: PosFloat = 0.5


_VFH_PROFILES: dict[str, dict[str, Any]] = {
    # Paper Table 2, read literally: 25 angular sectors, thresholds [5, 20], d_safe 8.5 m,
    # repulsive gain 3.5, distance limit 3.5 m. Cost weights are not in the paper (MATLAB's
    # controllerVFH defaults: target 5, current 2).
    "paper": dict(num_sectors=25, threshold_low=5.0, threshold_high=20.0, d_safe_m=8.5,
                  repulsive_gain=3.5, distance_limit_m=3.5, alpha=1.0, beta=5.0, gamma=2.0),
    # Tuned here (say so in every report): finer sectors and a neighbour safety distance that
    # matches the formation spacing, so repulsion acts on close neighbours only.
    "tuned": dict(num_sectors=72, threshold_low=3.0, threshold_high=8.0, d_safe_m=1.6,
                  repulsive_gain=3.5, distance_limit_m=2.5, alpha=0.2, beta=5.0, gamma=1.0),
}


class VfhConfig(Strict):
    """Improved VFH* with repulsion (Algorithm 1) and the safety filter around it."""

    profile: Literal["paper", "tuned"] = "paper"
    num_sectors: Annotated[int, Field(ge=4, le=720)]
    threshold_low: NonNegFloat
    threshold_high: NonNegFloat
    d_safe_m: NonNegFloat
    repulsive_gain: NonNegFloat
    distance_limit_m: PosFloat
    alpha: NonNegFloat
    beta: NonNegFloat
    gamma: NonNegFloat
    avoid_distance_m: PosFloat = 0.9  # forward clearance that engages avoidance
    clear_distance_m: PosFloat = 1.2  # clearance that releases it (hysteresis)
    stop_distance_m: PosFloat = 0.35  # never drive forward into anything closer
    corridor_half_width_m: PosFloat = 0.35  # half width swept ahead when checking clearance
    body_margin_m: NonNegFloat = 0.1  # added to the body radius for the swept mask and corridor
    heading_gain_per_s: PosFloat = 2.0  # avoid mode: omega = gain * heading error
    avoid_max_angular_speed_radps: PosFloat = 0.6  # avoid mode: turn-rate limit (gentle steering)
    # neighbour detection from the scan (no communication)
    unexplained_m: PosFloat = 0.25
    cluster_gap_m: PosFloat = 0.3
    robot_cluster_max_m: PosFloat = 0.8
    min_cluster_beams: Annotated[int, Field(ge=1)] = 2

    @model_validator(mode="before")
    @classmethod
    def _apply_profile(cls, data: Any) -> Any:
        data = dict(data or {})
        # an unknown profile falls back to paper's values, so the one error is the profile's
        base = _VFH_PROFILES.get(data.get("profile", "paper"), _VFH_PROFILES["paper"])
        return {**base, **data}

    @model_validator(mode="after")
    def _thresholds(self) -> VfhConfig:
        if self.threshold_low > self.threshold_high:
            raise ValueError("threshold_low must not exceed threshold_high")
        if self.clear_distance_m < self.avoid_distance_m:
            raise ValueError("clear_distance_m must be >= avoid_distance_m (hysteresis)")
        return self


class MclConfig(Strict):
    """Monte Carlo localisation (paper Algorithm 3; values from it)."""

    particle_min: Annotated[int, Field(ge=1)] = 50
    particle_max: Annotated[int, Field(ge=1)] = 5000
    initial_particles: Annotated[int, Field(ge=1)] = 500
    resampling_interval: Annotated[int, Field(ge=1)] = 1
    initial_cov_diag: tuple[NonNegFloat, NonNegFloat, NonNegFloat] = (0.05, 0.05, 0.05)
    num_beams: Annotated[int, Field(ge=1)] = 120
    measurement_noise_m: PosFloat = 0.25
    max_likelihood_distance_m: PosFloat = 3.5
    z_hit: Prob = 0.97
    z_rand: Prob = 0.03
    motion_noise: tuple[NonNegFloat, NonNegFloat, NonNegFloat, NonNegFloat] = (0.25, 0.25, 0.2, 0.2)
    update_thresholds: tuple[NonNegFloat, NonNegFloat, NonNegFloat] = (0.01, 0.01, 0.1)
    kld_epsilon: PosFloat = 0.05
    kld_z: Annotated[float, Field(gt=0, lt=1)] = 0.99
    kld_bin_m: PosFloat = 0.2
    kld_bin_rad: PosFloat = math.radians(10)
    # lose and recover (AMCL's; it suggests 0.001 and 0.1; 0: off, the paper's filter): random
    # particles replace a share 1 - fast / slow of the likelihood averages at resampling
    recovery_alpha_slow: Annotated[float, Field(ge=0, le=1)] = 0.0
    recovery_alpha_fast: Annotated[float, Field(ge=0, le=1)] = 0.0
    sensor_range_max_m: PosFloat = 10.0
    # split each map cell u x u before the distance transform: 1 is the paper's model (error
    # floor ~5 cm at 0.1 m cells), 2 measured ~2.3 cm at the same update cost
    likelihood_upsample: Annotated[int, Field(ge=1, le=4)] = 1
    # the agent stops (mode ``lost``) while its position std sqrt(var_x + var_y) exceeds this
    lost_std_m: PosFloat = 0.5

    @model_validator(mode="after")
    def _limits(self) -> MclConfig:
        if self.particle_min > self.particle_max:
            raise ValueError("particle_min must not exceed particle_max")
        if not self.particle_min <= self.initial_particles <= self.particle_max:
            raise ValueError("initial_particles must lie within [particle_min, particle_max]")
        return self


class TimeoutConfig(Strict):
    """Staleness limits, the fault defences of docs/design.md sections 4 and 6: every agent enters
    ``no_leader`` when its VL state is older than ``vl_timeout_s`` and stops when its sensors
    are older than ``sensor_timeout_s``; the world brakes a UGV whose agent sent no command for
    ``cmd_timeout_s``. An agent writes its checkpoint (estimate and covariance, atomically)
    every ``checkpoint_every_ticks``."""

    cmd_timeout_s: PosFloat = 0.5
    vl_timeout_s: PosFloat = 0.5
    sensor_timeout_s: PosFloat = 0.5
    checkpoint_every_ticks: Annotated[int, Field(ge=1)] = 10


# --------------------------------------------------------------------------- faults and metrics
class FaultConfig(Strict):
    """One scheduled fault (docs/design.md section 8), executed by the supervisor of ``up`` at
    simulated time ``at_s``. It lasts ``duration_s`` or until ``until_s`` (kill: for good;
    reset: an instant). ``delay`` adds ``delay_ms`` +- ``jitter_ms`` to each direction of the
    target's link; ``disturb`` adds a twist (``v_mps``, ``w_radps``) to an agent's UGV.
    The command-line spelling is parsed by ``dfcoa_net.ops.faults.parse_fault``."""

    kind: Literal["kill", "freeze", "restart", "delay", "partition", "reset", "disturb"]
    target: Annotated[str, Field(pattern=r"^(agent[0-9]+|leader)$")]
    at_s: NonNegFloat
    duration_s: PosFloat | None = None
    until_s: NonNegFloat | None = None
    delay_ms: Annotated[float, Field(ge=0, le=60_000)] = 0.0
    jitter_ms: Annotated[float, Field(ge=0, le=60_000)] = 0.0
    v_mps: Speed = 0.3
    w_radps: TurnRate = 0.0

    @model_validator(mode="after")
    def _window(self) -> FaultConfig:
        if self.duration_s is not None and self.until_s is not None:
            raise ValueError("give duration_s or until_s, not both")
        if self.until_s is not None and self.until_s <= self.at_s:
            raise ValueError("until_s must be after at_s")
        if self.kind in ("freeze", "restart", "partition", "delay", "disturb") and (
                self.end_s is None):
            raise ValueError(f"a {self.kind} fault needs duration_s or until_s")
        if self.kind == "disturb" and not self.target.startswith("agent"):
            raise ValueError("only an agent's UGV can be disturbed")
        if self.kind == "restart" and self.target == "leader":
            # a new leader has no state to resume from; a hot standby has (up --standby)
            raise ValueError("a leader is not restarted: run up --standby and kill it")
        return self

    @property
    def end_s(self) -> float | None:
        """When the fault ends (None: never, or an instant)."""
        if self.until_s is not None:
            return self.until_s
        return None if self.duration_s is None else self.at_s + self.duration_s


class SupervisorConfig(Strict):
    """What ``up`` does when a process dies without a fault having killed it: ``never``
    restart it (the run fails, naming it), or restart it ``on-failure`` after
    ``restart_backoff_s``, doubling each time, at most ``restart_max`` times per process."""

    restart: Literal["never", "on-failure"] = "never"
    restart_backoff_s: PosFloat = 1.0
    restart_max: Annotated[int, Field(ge=0, le=10_000)] = 3
    # a process that ran this long before it died counts as failing for the first time again
    # (its backoff starts over): a soak's restarts hours apart are not one crash loop
    restart_reset_s: PosFloat = 300.0
    # what one process of the fleet needs (measured by ``bench up``: about 200 MB RSS each), so
    # that a fleet too large for this machine is refused before it starts (``up --force``)
    memory_per_process_mb: PosFloat = 220.0
    # kept free on the run directory's filesystem for finishing a recording cut short by a full
    # disk (the MCAP footer, metrics.json, report.md)
    disk_reserve_mb: PosFloat = 4.0
    # run.mcap also holds the mission in Foxglove's schemas (docs/design.md section 9)
    record_foxglove: bool = True
    # fork every process from one pre-warmed Python (ops/zygote.py; docs/design.md section 1)
    fork_server: bool = True


class ChaosConfig(Strict):
    """``dfcoa-net soak --chaos``: a seeded random schedule of the existing faults (design
    section 12), about ``rate_per_h`` of them, none before ``first_at_s``, at least
    ``min_gap_s`` apart; ``kinds`` from kill, freeze, restart, delay, partition, leader-kill."""

    enabled: bool = False
    rate_per_h: Annotated[float, Field(gt=0, le=3600)] = 6.0
    seed: Annotated[int, Field(ge=0)] = 1
    kinds: Annotated[list[Literal["kill", "freeze", "restart", "delay", "partition",
                                  "leader-kill"]], Field(min_length=1)] = [
        "kill", "freeze", "restart", "delay", "partition", "leader-kill"]
    first_at_s: NonNegFloat = 120.0
    min_gap_s: PosFloat = 90.0
    freeze_s: tuple[PosFloat, PosFloat] = (2.0, 5.0)
    restart_gap_s: PosFloat = 3.0
    delay_ms: tuple[PosFloat, PosFloat] = (100.0, 300.0)
    delay_s: tuple[PosFloat, PosFloat] = (10.0, 30.0)
    partition_s: tuple[PosFloat, PosFloat] = (2.0, 5.0)


class SoakConfig(Strict):
    """A soak (``dfcoa-net soak``, docs/design.md section 12): its intervals, segments and the
    verdict's criteria (every one a user may change)."""

    interval_s: Annotated[float, Field(ge=0.5, le=3600)] = 10.0  # latency intervals (.hlog)
    resources_every_s: Annotated[float, Field(ge=0.2, le=3600)] = 5.0  # psutil samples
    warmup_s: NonNegFloat = 300.0  # excluded from the RSS slopes and the latency baseline
    segment_s: PosFloat = 600.0  # a new MCAP segment this often ...
    segment_mb: PosFloat = 256.0  # ... or at this size
    keep_segments: Annotated[int, Field(ge=1)] | None = None  # the newest N (None: all)
    recovery_s: NonNegFloat = 30.0  # after a fault's window: the fleet's time to recover
    lap_max_s: PosFloat = 1800.0  # a lap longer than this is closed as unfinished
    p99_factor: Annotated[float, Field(ge=1.0)] = 2.0  # interval p99 <= this x the baseline
    rss_slope_mb_per_h: NonNegFloat = 1.0  # per process, after warm-up
    min_stability_pct: Annotated[float, Field(ge=0, le=100)] = 99.0  # per lap, fault-free ticks
    max_lost: Annotated[int, Field(ge=0)] = 0  # messages lost on reliable topics outside faults
    chaos: ChaosConfig = ChaosConfig()


class MetricsConfig(Strict):
    """Thresholds and weights of docs/design.md section 7."""

    tau_c_m: PosFloat = 0.5
    tau_s_m: PosFloat = 0.5
    fste_window_s: PosFloat = 2.0
    # off its slot (tau_c_m), under stuck_move_m driven in this long: stuck (metrics.progress)
    stuck_window_s: PosFloat = 20.0
    stuck_move_m: PosFloat = 0.5
    # R sums ordered pairs i != j (Eq. 11 as printed), so each pair counts twice: lambda1 = 0.5
    # makes one pair at d_crit score exactly 1, as docs/design.md section 7 intends.
    risk_lambda1: NonNegFloat = 0.5
    risk_lambda2: NonNegFloat = 1.0
    risk_d_crit_m: PosFloat = 0.5
    risk_sensing_range_m: PosFloat = 3.5


# --------------------------------------------------------------------------- network
class NetworkConfig(Strict):
    """Zenoh settings of one process (docs/design.md sections 1-3): client of its host's router,
    multicast scouting off, explicit endpoints, a short lease so a dead or frozen process is
    noticed within about two leases."""

    fleet: Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,64}$")] = "default"
    connect: list[Endpoint] = []  # endpoints, e.g. "tcp/127.0.0.1:7447"
    listen: list[Endpoint] = []  # router only
    lease_s: Annotated[float, Field(ge=0.2, le=60)] = 1.0
    # lockstep's links get a longer lease: two busy loops on a 2-core machine starved a
    # process's Zenoh threads past 1 s in about 1 run of 4 (a token lost and back at once, a
    # message lost with it); determinism matters more there than noticing a freeze in 1 s
    lockstep_lease_s: Annotated[float, Field(ge=0.2, le=60)] = 3.0
    keep_alive: Annotated[int, Field(ge=1, le=16)] = 4  # keep-alives per lease
    # batches of 64 kB a link may queue (Zenoh allows 1-16, default 2): room for every scan of
    # a large fleet's tick (docs/design.md section 1, "Scale-out")
    tx_queue_batches: Annotated[int, Field(ge=1, le=16)] = 16
    close_timeout_s: PosFloat = 5.0  # zenoh can hang at close: never wait longer
    startup_timeout_s: PosFloat = 60.0  # the world waits this long for every token
    lockstep_deadline_s: PosFloat = 5.0  # lockstep: an answer later than this is a miss
    plan_every_ticks: Annotated[int, Field(ge=1)] = 50  # the leader re-sends its plan
    # a message more than this many ticks past the newest tick its receiver knows of (its
    # clock, or the other stream it pairs with) is implausible: dropped, never adopted
    tick_horizon: Annotated[int, Field(ge=1, le=1000)] = 5
    # after the world's last word, the recorder waits this long for every tick up to it
    drain_grace_s: PosFloat = 10.0
    # the mission ends when the world declares it done; a world that vanished without doing so
    # (killed, or this host cut off) ends it for the others after this long
    world_gone_s: PosFloat = 15.0
    # a process ``up`` started watches the supervisor's token (``supervisor``: its id) and
    # stops when it has been gone this long (the parent-death signal is the fast path)
    supervisor: Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,64}$")] | None = None
    supervisor_gone_s: PosFloat = 10.0
    # every process publishes its latency histograms and sequence counts this often
    telemetry_interval_s: Annotated[float, Field(ge=0.5, le=3600)] = 10.0
    # the fleet's secrets and this process's identity in them (None: --insecure; design 13)
    secrets: Path | None = None
    identity: Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,64}$")] | None = None
    # an operator's own Zenoh settings (JSON5), applied over the generated ones
    zenoh_config: Path | None = None


class LogConfig(Strict):
    """Log lines of a process (``dfcoa_net.logs``): the lowest level written, and JSON lines
    instead of text (``--log-level``, ``--log-json``)."""

    level: Literal["debug", "info", "warning", "error"] = "info"
    json_lines: bool = False


# --------------------------------------------------------------------------- scenario
class Scenario(Strict):
    """One experiment: map, start and goal, fleet, every algorithm's parameters, time, seed,
    disturbances and the fault schedule (``faults`` are executed by the supervisor of the
    networked run; the in-process ``simulate`` has no processes to fault)."""

    name: str
    description: str = ""
    notes: str = ""
    dt_s: Annotated[float, Field(ge=0.001, le=1.0)] = 0.1
    # a cap: the run ends settle_s after the VL reaches the goal; at most a week
    duration_s: Annotated[float, Field(gt=0, le=604_800)] = 90.0
    settle_s: Annotated[float, Field(ge=0, le=3600)] = 3.0
    # after the VL reaches the goal, wait up to this long for the formation's centroid to
    # reach it (goal radius + tau_c) before settle_s; 0: the paper's run, ended by the VL
    goal_wait_s: Annotated[float, Field(ge=0, le=3600)] = 0.0
    seed: Annotated[int, Field(ge=0)] = 1
    start: tuple[Finite, Finite]
    start_heading_rad: Finite | None = None  # None: along the first leg of the plan
    goal: tuple[Finite, Finite]
    map: MapConfig = MapConfig()
    formation: FormationConfig = FormationConfig()
    robot: RobotConfig = RobotConfig()
    lidar: LidarConfig = LidarConfig()
    odometry: OdometryConfig = OdometryConfig()
    leader: LeaderConfig = LeaderConfig()
    controller: ControllerConfig = ControllerConfig()
    vfh: VfhConfig = VfhConfig()
    mcl: MclConfig = MclConfig()
    timeouts: TimeoutConfig = TimeoutConfig()
    metrics: MetricsConfig = MetricsConfig()
    disturbances: list[DisturbanceConfig] = []
    obstacles: Annotated[list[ObstacleConfig], Field(max_length=64)] = []
    faults: list[FaultConfig] = []
    supervisor: SupervisorConfig = SupervisorConfig()
    soak: SoakConfig = SoakConfig()

    @property
    def n_ticks(self) -> int:
        return int(round(self.duration_s / self.dt_s))

    def with_overrides(self, **changes: Any) -> Scenario:
        """A validated copy with dotted-path overrides, e.g. ``{"formation.n_agents": 8}``.

        ``{"vfh.profile": "tuned"}`` switches profile: values equal to the old profile's are
        dropped so the new profile's take their place, values set on top of it are kept.
        """
        data = self.model_dump()
        if "vfh.profile" in changes:
            old = _VFH_PROFILES[self.vfh.profile]
            data["vfh"] = {k: v for k, v in data["vfh"].items() if not (k in old and old[k] == v)}
        for dotted, value in changes.items():
            node = data
            *parents, leaf = dotted.split(".")
            for p in parents:
                node = node.setdefault(p, {})
            node[leaf] = value
        return Scenario.model_validate(data)

    @model_validator(mode="after")
    def _disturbed_agents_exist(self) -> Scenario:
        for i, d in enumerate(self.disturbances):
            if d.agent > self.formation.n_agents:
                raise ValueError(f"disturbances.{i}.agent: no agent {d.agent} "
                                 f"(formation.n_agents = {self.formation.n_agents})")
        for i, f in enumerate(self.faults):
            if f.target.startswith("agent") and not (
                    1 <= int(f.target[5:]) <= self.formation.n_agents):
                raise ValueError(f"faults.{i}.target: no {f.target} "
                                 f"(formation.n_agents = {self.formation.n_agents})")
        return self


# --------------------------------------------------------------------------- experiments
class ConditionConfig(Strict):
    """One condition of a sweep: a name and the faults (``--fault`` spelling) of its runs."""

    name: Annotated[str, Field(min_length=1, max_length=64)]
    faults: list[str] = []
    standby: bool = False


class MapSweepConfig(Strict):
    """A sweep over maps (docs/design.md section 8): ROS maps of ``ros_dir``, ``movingai``
    maps, ``random`` seeded fields; each with every fleet size of ``agents``, in one process."""

    ros_dir: str | None = None  # relative to the experiment file
    movingai: list[str] = []
    cell_m: PosFloat = 0.5
    random: Annotated[int, Field(ge=0, le=10_000)] = 0
    random_size_m: Annotated[float, Field(ge=10, le=200)] = 25.0
    densities: list[Annotated[float, Field(ge=0, lt=0.6)]] = [0.05, 0.1, 0.15, 0.2]
    agents: Annotated[list[Annotated[int, Field(ge=1, le=64)]], Field(min_length=1)] = [4]
    adapt: bool = False  # the formation adapts to the space (formation.adapt) on every map
    # scenario settings for every run, dotted: { goal_wait_s = 60.0 }
    overrides: dict[str, Any] = {}


class ExperimentConfig(Strict):
    """A fault-injection sweep (``dfcoa-net experiment FILE``): every condition on fresh
    fleets, once per seed; or, with ``maps``, a sweep over maps. ``scenario`` is a bundled name
    or a path relative to this file."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,64}$")]
    description: str = ""
    scenario: str = "scenario1"
    agents: Annotated[int, Field(ge=1, le=256)] = 4
    mode: Mode = Mode.realtime
    speed: PosFloat = 1.0
    seeds: Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=1)] = [1]
    duration_s: PosFloat | None = None  # override the scenario's cap
    conditions: list[ConditionConfig] = []
    maps: MapSweepConfig | None = None

    @model_validator(mode="after")
    def _what(self) -> ExperimentConfig:
        if not self.conditions and self.maps is None:
            raise ValueError("an experiment needs [[conditions]] or [maps]")
        return self
