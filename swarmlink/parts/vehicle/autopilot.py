"""The glider's inner loops and guidance: pure (state and sim time in, surface commands out).

Loops, outermost first (docs/theory.md §17, the reference point it tracks):

* guidance -> (bank, airspeed) or (bank, pitch):
  (a) velocity setpoint: track the commanded ground course; fly the commanded speed clamped to the
      envelope (a glider cannot fly slower than stall or hover);
  (b) attitude setpoint: hold bank and pitch, bank clamped to the bank limit, pitch clamped so the
      airspeed stays inside the envelope (stall margin);
  (c) position setpoint: fly to the point and orbit it (Beard & McLain vector field, "Small Unmanned
      Aircraft" 2012, eq. 10.13, plus a V/R turn-rate feed-forward near the circle), radius never
      below the envelope's orbit minimum;
  failsafe: no setpoint for ``setpoint_timeout_s`` of sim time -> orbit the point where the
  failsafe began at ``orbit_radius_m``, clockwise, at cruise airspeed;
  final glide (c and failsafe): once the straight line to the orbit's centre is no steeper than the
  glider's present glide, it leaves the circle and flies that line to touch down on the centre,
  pitch holding the descent angle to the point (a spot landing: the speed it carries is the
  energy it trades), so where it lands does not depend on where it was on its circle.
* airspeed hold through pitch (no throttle): too fast -> pitch up.
* attitude hold: aileron from bank error and roll rate, elevator from pitch error and pitch rate,
  rudder against sideslip (turn coordination).

Angles in radians, NED frame about the home point, surface commands normalised to [-1, 1] with
JSBSim's signs (positive elevator = nose down, positive aileron = roll right).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import NamedTuple

from swarmlink.errors import ParameterError

G_M_S2 = 9.80665  # standard gravity (ISO 80000-3)


def wrap_pi(angle_rad: float) -> float:
    """Angle wrapped into [-π, π)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


@dataclass(frozen=True)
class Envelope:
    """What the airframe can do; checked once here so guidance never asks for the impossible."""

    airspeed_stall_m_s: float
    airspeed_min_m_s: float  # stall × margin: the slowest the autopilot will fly
    airspeed_cruise_m_s: float  # failsafe and default speed (best glide)
    airspeed_max_m_s: float
    bank_max_rad: float = math.radians(45.0)
    pitch_min_rad: float = math.radians(-30.0)
    pitch_max_rad: float = math.radians(20.0)
    orbit_radius_min_m: float | None = None  # tightest circle guidance holds to ±20%;
    # None: 4 × the cruise turn radius at the bank limit (minisgs measured: 20 m, bench/sitl.py)

    def __post_init__(self) -> None:
        speeds = (
            self.airspeed_stall_m_s,
            self.airspeed_min_m_s,
            self.airspeed_cruise_m_s,
            self.airspeed_max_m_s,
        )
        if not all(math.isfinite(v) for v in speeds) or not (
            0.0 < speeds[0] < speeds[1] <= speeds[2] <= speeds[3]
        ):
            raise ParameterError(
                "envelope airspeeds must satisfy 0 < stall < min <= cruise <= max, got "
                f"{speeds!r}"
            )
        if not 0.0 < self.bank_max_rad < math.radians(80.0):
            raise ParameterError(f"bank_max_rad must be in (0, 80°), got {self.bank_max_rad!r}")
        if not self.pitch_min_rad < 0.0 < self.pitch_max_rad:
            raise ParameterError("pitch limits must satisfy pitch_min < 0 < pitch_max")
        if self.orbit_radius_min_m is not None and not self.orbit_radius_min_m > 0.0:
            raise ParameterError(f"orbit_radius_min_m must be > 0, got {self.orbit_radius_min_m}")

    def min_turn_radius_m(self, airspeed_m_s: float) -> float:
        """Level coordinated turn at the bank limit: R = V² / (g tan φ_max)."""
        return airspeed_m_s**2 / (G_M_S2 * math.tan(self.bank_max_rad))

    def orbit_min_m(self) -> float:
        """The smallest orbit radius the guidance will fly."""
        if self.orbit_radius_min_m is not None:
            return self.orbit_radius_min_m
        return 4.0 * self.min_turn_radius_m(self.airspeed_cruise_m_s)

    def clamp_airspeed(self, airspeed_m_s: float) -> float:
        return clamp(airspeed_m_s, self.airspeed_min_m_s, self.airspeed_max_m_s)


@dataclass(frozen=True)
class Gains:
    """Loop gains; tuned on JSBSim's ``minisgs`` at its reference dynamic pressure ``qbar_ref_pa``
    and scheduled as qbar_ref/qbar for the surface loops (surface effectiveness grows with qbar)."""

    roll_kp: float = 4.0  # aileron per rad of bank error
    roll_ki: float = 0.5  # aileron per rad·s
    roll_kd: float = 0.6  # aileron per rad/s of roll rate
    pitch_kp: float = 2.0  # elevator per rad of pitch error
    pitch_ki: float = 1.0  # elevator per rad·s
    pitch_kd: float = 0.3  # elevator per rad/s of pitch rate
    yaw_k_beta: float = 4.0  # rudder per rad of sideslip
    yaw_k_r: float = 0.2  # rudder per rad/s of yaw-rate error (damper)
    speed_kp: float = 0.08  # rad of pitch per m/s of airspeed error, at cruise_ref_m_s
    speed_ki: float = 0.02  # rad of pitch per m, at cruise_ref_m_s
    cruise_ref_m_s: float = 7.0  # the speed gains scale as cruise_ref / cruise (phugoid ∝ V)
    pitch_trim_rad: float = math.radians(-4.0)  # about the best-glide pitch of minisgs
    course_k: float = 0.5  # 1/s: commanded turn rate per rad of course error
    orbit_k: float = 2.0  # vector-field gain k_orbit (Beard & McLain eq. 10.13), dimensionless
    orbit_length_m: float = 30.0  # floor of the field's length scale (tuned on minisgs)
    qbar_ref_pa: float = 30.0  # dynamic pressure the surface gains were tuned at (≈ 7 m/s)
    integrator_limit: float = 0.3  # |integral term| cap, surface units (anti wind-up)
    glide_slope_tau_s: float = 3.0  # time constant of the glide-slope estimate (≫ phugoid swing)
    final_k_gamma: float = 2.0  # final glide: rad of pitch per rad of descent-angle error
    final_gamma_max_rad: float = math.radians(20.0)  # final glide: steepest descent angle aimed at
    final_aim_m: float = 3.0  # final glide: closer than this the course stops chasing the point


class AircraftState(NamedTuple):
    """What the autopilot reads each tick, SI units, NED about the home point; a named tuple, as
    it is built at the inner loops' rate and a frozen dataclass's keyword init costs ten times
    more."""

    north_m: float
    east_m: float
    alt_m: float  # above home
    v_north_m_s: float
    v_east_m_s: float
    v_down_m_s: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    roll_rate_rad_s: float
    pitch_rate_rad_s: float
    yaw_rate_rad_s: float
    airspeed_m_s: float
    beta_rad: float
    qbar_pa: float

    @property
    def ground_speed_m_s(self) -> float:
        return math.hypot(self.v_north_m_s, self.v_east_m_s)

    @property
    def course_rad(self) -> float:
        """Ground course; heading when too slow for the course to mean anything."""
        if self.ground_speed_m_s < 1.0:
            return self.yaw_rad
        return math.atan2(self.v_east_m_s, self.v_north_m_s)


@dataclass(frozen=True)
class VelocitySetpoint:
    v_north_m_s: float
    v_east_m_s: float


@dataclass(frozen=True)
class AttitudeSetpoint:
    roll_rad: float
    pitch_rad: float


@dataclass(frozen=True)
class PositionSetpoint:
    north_m: float
    east_m: float
    radius_m: float | None = None  # None: the autopilot's orbit radius
    clockwise: bool = True


Setpoint = VelocitySetpoint | AttitudeSetpoint | PositionSetpoint

SPEED_MAX_M_S = 100.0  # a velocity setpoint beyond this is a bad packet, not a wish (glider ≪ 100)
POSITION_MAX_M = 1.0e6  # 1000 km from home: beyond any deployment area
ATTITUDE_MAX_RAD = math.radians(90.0)  # |roll|, |pitch| beyond this is not an attitude target
TURN_HOLD_RAD = math.radians(135.0)  # final glide: a course error beyond this keeps its turn side
SPEED_INTEGRATOR_LIMIT_RAD = 0.3  # |pitch from the airspeed integrator| cap (anti wind-up), ~17°


def check_setpoint(sp: Setpoint) -> str | None:
    """Why ``sp`` is unusable (NaN, out of range, no course), or None if it is usable."""
    values = [float(v) for v in vars(sp).values() if isinstance(v, float | int)]
    if not all(math.isfinite(v) for v in values):
        return f"non-finite field in {sp!r}"
    if isinstance(sp, VelocitySetpoint):
        speed = math.hypot(sp.v_north_m_s, sp.v_east_m_s)
        if speed > SPEED_MAX_M_S:
            return f"ground speed {speed:.1f} m/s above {SPEED_MAX_M_S} m/s"
        if speed < 0.1:
            return "horizontal velocity below 0.1 m/s has no course (a glider cannot hover)"
    elif isinstance(sp, AttitudeSetpoint):
        if abs(sp.roll_rad) > ATTITUDE_MAX_RAD or abs(sp.pitch_rad) > ATTITUDE_MAX_RAD:
            return f"attitude beyond ±90°: {sp!r}"
    elif isinstance(sp, PositionSetpoint):
        if math.hypot(sp.north_m, sp.east_m) > POSITION_MAX_M:
            return f"target more than {POSITION_MAX_M:.0f} m from home"
        if sp.radius_m is not None and not 0.0 < sp.radius_m <= POSITION_MAX_M:
            return f"orbit radius {sp.radius_m!r} m out of (0, {POSITION_MAX_M:.0f}]"
    return None


class Mode(enum.IntEnum):
    """What the autopilot is flying (the MAVLink face maps it onto ArduPlane's mode numbers)."""

    FAILSAFE = 0  # no setpoint for setpoint_timeout_s: orbit where the failsafe began
    VELOCITY = 1
    ATTITUDE = 2
    POSITION = 3
    LANDED = 4


class Controls(NamedTuple):
    aileron: float
    elevator: float
    rudder: float


@dataclass
class _Integrators:
    roll: float = 0.0
    pitch: float = 0.0
    speed: float = 0.0


def orbit_course_rad(
    north_m: float,
    east_m: float,
    centre_n_m: float,
    centre_e_m: float,
    radius_m: float,
    clockwise: bool,
    k_orbit: float,
    length_m: float,
) -> float:
    """Desired course of the orbit vector field (Beard & McLain eq. 10.13, with the slope's length
    scale floored at ``length_m`` so a small circle does not make the loop gain explode):
    χ_d = γ + λ(π/2 + atan(k (d − R)/max(R, L))); far away it points at the centre, on the circle
    along it."""
    dn, de = north_m - centre_n_m, east_m - centre_e_m
    d = math.hypot(dn, de)
    gamma = math.atan2(de, dn)
    lam = 1.0 if clockwise else -1.0
    slope = k_orbit * (d - radius_m) / max(radius_m, length_m)
    return wrap_pi(gamma + lam * (math.pi / 2.0 + math.atan(slope)))


def orbit_turn_rate_ff(
    distance_m: float, radius_m: float, speed_m_s: float, clockwise: bool, length_m: float
) -> float:
    """Feed-forward turn rate of the circle, ω = ±V/R, faded out linearly as |d − R| grows to
    max(R, L), so the field's steady radius error shrinks on the circle and nothing changes far
    away."""
    weight = max(0.0, 1.0 - abs(distance_m - radius_m) / max(radius_m, length_m))
    return (1.0 if clockwise else -1.0) * weight * speed_m_s / radius_m


def bank_for_course(
    course_err_rad: float,
    airspeed_m_s: float,
    course_k: float,
    bank_max_rad: float,
    turn_rate_ff_rad_s: float = 0.0,
) -> float:
    """Coordinated-turn bank for a turn rate ω = k·Δχ + ω_ff: φ = atan(V ω / g), within ±φ_max."""
    omega = course_k * course_err_rad + turn_rate_ff_rad_s
    return clamp(math.atan(airspeed_m_s * omega / G_M_S2), -bank_max_rad, bank_max_rad)


@dataclass
class Autopilot:
    """Guidance + inner loops. Call :meth:`command` with a checked setpoint, :meth:`update` each tick."""

    envelope: Envelope
    gains: Gains = field(default_factory=Gains)
    setpoint_timeout_s: float = 1.0  # no setpoint for more than 1 s -> failsafe
    orbit_radius_m: float = 30.0  # position setpoints without a radius, and the failsafe orbit
    guided_airspeed_m_s: float | None = None  # MAV_CMD_DO_CHANGE_SPEED; None: cruise (best glide)
    final_glide: bool = True  # False: circle a position target down to the ground

    def __post_init__(self) -> None:
        if not (math.isfinite(self.setpoint_timeout_s) and self.setpoint_timeout_s > 0.0):
            raise ParameterError(f"setpoint_timeout_s must be > 0, got {self.setpoint_timeout_s!r}")
        if not (math.isfinite(self.orbit_radius_m) and self.orbit_radius_m > 0.0):
            raise ParameterError(f"orbit_radius_m must be > 0, got {self.orbit_radius_m!r}")
        self._setpoint: Setpoint | None = None
        self._setpoint_s = -math.inf
        self._held = False  # a station's target: it stands until replaced, no timeout
        self._failsafe: PositionSetpoint | None = None  # the orbit where the failsafe began
        self._final_course: float | None = None  # set while on the final glide
        self._glide_slope = 0.0  # sink ÷ ground speed, low-passed (the phugoid is not the glide)
        self._i = _Integrators()
        self._landed = False
        self.bank_cmd_rad = 0.0
        self.pitch_cmd_rad = 0.0
        self.airspeed_cmd_m_s = self.envelope.airspeed_cruise_m_s

    # -- setpoints and mode ---------------------------------------------------------------------

    def command(self, setpoint: Setpoint, now_s: float, held: bool = False) -> None:
        """Take a setpoint received at sim time ``now_s``; an unusable one (see
        :func:`check_setpoint`, which the MAVLink face applies first) raises ParameterError.
        ``held``: it stands until the next one (a flight mode's target), without the timeout."""
        why = check_setpoint(setpoint)
        if why is not None:
            raise ParameterError(why)
        if type(setpoint) is not type(self._setpoint):
            self._i.speed = 0.0
            self._final_course = None
        self._setpoint = setpoint
        self._setpoint_s = now_s
        self._held = held
        self._failsafe = None

    def release(self) -> None:
        """Drop a held target: the next setpoint flies, and without one the failsafe begins."""
        if self._held:
            self._held = False
            self._setpoint_s = -math.inf

    def set_landed(self) -> None:
        self._landed = True

    @property
    def on_final(self) -> bool:
        """Flying the final glide onto the position target (or the failsafe orbit's centre)."""
        return self._final_course is not None

    def mode(self, now_s: float) -> Mode:
        if self._landed:
            return Mode.LANDED
        sp = self._setpoint
        if sp is None or (not self._held and now_s - self._setpoint_s > self.setpoint_timeout_s):
            return Mode.FAILSAFE
        if isinstance(sp, VelocitySetpoint):
            return Mode.VELOCITY
        if isinstance(sp, AttitudeSetpoint):
            return Mode.ATTITUDE
        return Mode.POSITION

    def orbit_radius_for(self, radius_m: float | None) -> float:
        """The radius actually flown: the requested one, never below the envelope's orbit minimum
        (itself above the aerodynamic minimum turn radius)."""
        r = self.orbit_radius_m if radius_m is None else radius_m
        return max(r, self.envelope.orbit_min_m())

    # -- the loops ------------------------------------------------------------------------------

    def update(self, s: AircraftState, now_s: float, dt_s: float) -> Controls:
        """Surface commands for this tick (``dt_s`` of sim time since the last one)."""
        env, g = self.envelope, self.gains
        mode = self.mode(now_s)
        if mode is Mode.LANDED:
            return Controls(0.0, 0.0, 0.0)
        slope = s.v_down_m_s / max(s.ground_speed_m_s, 1.0)
        self._glide_slope += min(dt_s / g.glide_slope_tau_s, 1.0) * (slope - self._glide_slope)
        sp = self._setpoint
        if mode is Mode.FAILSAFE:
            if self._failsafe is None:  # made once: a frozen dataclass costs 2 µs per update
                self._failsafe = PositionSetpoint(s.north_m, s.east_m, radius_m=None,
                                                  clockwise=True)
                self._final_course = None
            sp = self._failsafe
        assert sp is not None
        if isinstance(sp, PositionSetpoint) and self.final_glide and self._final_glide_due(s, sp):
            bank, pitch = self._final_glide(s, sp)
        elif isinstance(sp, AttitudeSetpoint):
            bank = clamp(sp.roll_rad, -env.bank_max_rad, env.bank_max_rad)
            pitch = clamp(sp.pitch_rad, *self._pitch_margin(s.airspeed_m_s, env.airspeed_min_m_s))
            self.airspeed_cmd_m_s = s.airspeed_m_s
        else:
            omega_ff = 0.0
            if isinstance(sp, VelocitySetpoint):
                course = math.atan2(sp.v_east_m_s, sp.v_north_m_s)
                self.airspeed_cmd_m_s = env.clamp_airspeed(math.hypot(sp.v_north_m_s, sp.v_east_m_s))
            else:
                guided = self.guided_airspeed_m_s if mode is not Mode.FAILSAFE else None
                self.airspeed_cmd_m_s = env.clamp_airspeed(guided or env.airspeed_cruise_m_s)
                radius = self.orbit_radius_for(sp.radius_m)
                course = orbit_course_rad(
                    s.north_m, s.east_m, sp.north_m, sp.east_m, radius, sp.clockwise,
                    g.orbit_k, g.orbit_length_m,
                )
                d = math.hypot(s.north_m - sp.north_m, s.east_m - sp.east_m)
                omega_ff = orbit_turn_rate_ff(
                    d, radius, s.ground_speed_m_s, sp.clockwise, g.orbit_length_m
                )
            err = wrap_pi(course - s.course_rad)
            bank = bank_for_course(err, s.airspeed_m_s, g.course_k, env.bank_max_rad, omega_ff)
            pitch = self._speed_loop(s.airspeed_m_s, dt_s)
        pitch = clamp(pitch, env.pitch_min_rad, env.pitch_max_rad)
        self.bank_cmd_rad, self.pitch_cmd_rad = bank, pitch
        return self._attitude_loop(s, bank, pitch, dt_s)

    def _final_glide_due(self, s: AircraftState, sp: PositionSetpoint) -> bool:
        """Once the descent angle to the point is no steeper than the present glide, go straight
        in; the decision stands until the setpoint changes kind (or the failsafe begins)."""
        if self._final_course is None:
            dn, de = sp.north_m - s.north_m, sp.east_m - s.east_m
            turn = abs(wrap_pi(math.atan2(de, dn) - s.course_rad))
            path = math.hypot(dn, de) + turn * self.envelope.min_turn_radius_m(s.airspeed_m_s)
            if s.alt_m > path * self._glide_slope:
                return False
            self._final_course = s.course_rad
        return True

    def _final_glide(self, s: AircraftState, sp: PositionSetpoint) -> tuple[float, float]:
        """(bank, pitch) onto the point: course at it (held once within ``final_aim_m``), pitch
        for the descent angle γ_d = atan(h/d), within the stall/overspeed margins."""
        env, g = self.envelope, self.gains
        dn, de = sp.north_m - s.north_m, sp.east_m - s.east_m
        d = math.hypot(dn, de)
        if d > g.final_aim_m:
            self._final_course = math.atan2(de, dn)
        assert self._final_course is not None
        err = wrap_pi(self._final_course - s.course_rad)
        if abs(err) > TURN_HOLD_RAD and self.bank_cmd_rad != 0.0:
            # the point behind: keep turning the way the turn began, or the error's sign flips
            # with every tick around ±180° and the glider flies straight on, away from the point
            err = math.copysign(abs(err), self.bank_cmd_rad)
        bank = bank_for_course(err, s.airspeed_m_s, g.course_k, env.bank_max_rad)
        gamma_d = min(math.atan2(max(s.alt_m, 0.0), d), g.final_gamma_max_rad)
        gamma = math.atan2(s.v_down_m_s, max(s.ground_speed_m_s, 1.0))
        pitch = s.pitch_rad - g.final_k_gamma * (gamma_d - gamma)
        self.airspeed_cmd_m_s = s.airspeed_m_s
        # stretching a glide slower than best glide (cruise) only shortens it
        return bank, clamp(pitch, *self._pitch_margin(s.airspeed_m_s, env.airspeed_cruise_m_s))

    def _pitch_margin(self, airspeed_m_s: float, slowest_m_s: float) -> tuple[float, float]:
        """Pitch range that keeps the airspeed inside [slowest, max] (at least the stall margin)
        when pitch is commanded directly rather than through the speed loop."""
        env, g = self.envelope, self.gains
        kp = g.speed_kp * self._speed_scale
        return (
            g.pitch_trim_rad + kp * (airspeed_m_s - env.airspeed_max_m_s),
            g.pitch_trim_rad + kp * (airspeed_m_s - slowest_m_s),
        )

    def _speed_loop(self, airspeed_m_s: float, dt_s: float) -> float:
        """Pitch for the commanded airspeed: too fast -> pitch up (PI, integrator clamped)."""
        g = self.gains
        err = airspeed_m_s - self.airspeed_cmd_m_s
        scale = self._speed_scale
        lim = SPEED_INTEGRATOR_LIMIT_RAD
        self._i.speed = clamp(self._i.speed + scale * g.speed_ki * err * dt_s, -lim, lim)
        return g.pitch_trim_rad + scale * g.speed_kp * err + self._i.speed

    @property
    def _speed_scale(self) -> float:
        """Speed gains scale as cruise_ref / cruise: the phugoid slows as the airframe flies faster."""
        return self.gains.cruise_ref_m_s / self.envelope.airspeed_cruise_m_s

    def _attitude_loop(self, s: AircraftState, bank: float, pitch: float, dt_s: float) -> Controls:
        g = self.gains
        sched = clamp(g.qbar_ref_pa / max(s.qbar_pa, 1.0), 0.25, 4.0)
        lim = g.integrator_limit
        roll_err = wrap_pi(bank - s.roll_rad)
        self._i.roll = clamp(self._i.roll + g.roll_ki * roll_err * dt_s, -lim, lim)
        aileron = sched * (g.roll_kp * roll_err - g.roll_kd * s.roll_rate_rad_s) + self._i.roll
        pitch_err = pitch - s.pitch_rad
        self._i.pitch = clamp(self._i.pitch + g.pitch_ki * pitch_err * dt_s, -lim, lim)
        nose_up = sched * (g.pitch_kp * pitch_err - g.pitch_kd * s.pitch_rate_rad_s) + self._i.pitch
        # coordinated turn: r = g/V sin φ cos θ; rudder cancels sideslip and damps yaw-rate error.
        # JSBSim's positive rudder yaws the nose left (minisgs Cn_δr < 0), hence the minus sign.
        r_ref = G_M_S2 / max(s.airspeed_m_s, 1.0) * math.sin(s.roll_rad) * math.cos(s.pitch_rad)
        rudder = -sched * (g.yaw_k_beta * s.beta_rad + g.yaw_k_r * (r_ref - s.yaw_rate_rad_s))
        return Controls(clamp(aileron, -1.0, 1.0), clamp(-nose_up, -1.0, 1.0),
                        clamp(rudder, -1.0, 1.0))
