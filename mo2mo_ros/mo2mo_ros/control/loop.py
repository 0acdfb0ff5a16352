"""The controller's loop logic (ROS-free): modes, lockstep period matching, hold, watchdog, replay.

`ControlLoop` wraps the law (law.py BilateralController) with what a controller does around it,
per period and on the steady clock. It is driven by calls and answers through an `Outputs`:

    loop = ControlLoop(BilateralController(config), outputs=outputs)
    forces = loop.update(t_ns, {'leader': x_l, 'follower': x_f}, now)   # one period, both robots
    loop.receive(role, t_ns, x, now)      # or one robot's state at a time (over DDS)
    loop.tick(now)                        # every SAFETY_TICK s of steady clock: stall, hold, watchdog

Units: stamps t [ns] of the robots' clock (sim time in lockstep), now [s] of a steady clock,
positions [m], forces [N] (signs: robots/robot.py). The rules (docs/robot_loop.md):

- lockstep: period k is answered once every robot in `robots` has sent its state stamped t_k;
  robots at different periods are answered alone (idle law) until they meet; a state stamped as
  the last answered one is a re-announcement ('repeat': the caller re-sends the same answer), an
  older one is dropped; stamps must advance by the controller's period (else zero force, idle).
- realtime: each state is answered as it comes.
- hold (bilateral): a robot silent for hold_timeout -> zero force to every robot until heard again.
- watchdog: no state from a needed robot for watchdog_periods x period -> zero force, idle.
- e-stop: zero force, idle, and latched: every mode request is refused, with the reason, until
  an explicit resume() (`mo2mo mode bilateral`: ~/resume, then ~/set_mode); zero force still
  until a mode is requested after it.
"""
from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Mapping

import numpy as np

from mo2mo_ros.control.law import BilateralController
from mo2mo_ros.core.names import ROLES
from mo2mo_ros.core.replay import TrajectoryLimits

IDLE, BILATERAL, MOTION_COPY = 'idle', 'bilateral', 'motion_copy'
MODES = (IDLE, BILATERAL, MOTION_COPY)
#: [s] steady-clock period of the hold, watchdog and stall checks (tick())
SAFETY_TICK = 0.01
#: how a latched e-stop's reason begins (the controller's ~/status message says it while
#: latched: the operator refuses its goals on it)
ESTOP_LATCHED = 'e-stop latched'
#: how to end the latch, in every refusal
RESUME_HINT = '`mo2mo mode bilateral` (or ~/resume, then ~/set_mode) resumes'


@dataclass(frozen=True)
class EStopLatch:
    """When the e-stop latched: the robots' clock (the newest period answered) [ns], the wall
    clock (time.time()) and the steady clock [s]."""
    stamp_ns: int
    wall: float
    steady: float

    def reason(self) -> str:
        """Why a request is refused, and how to resume, in one line."""
        at = time.strftime('%H:%M:%S', time.localtime(self.wall))
        return (f'{ESTOP_LATCHED} since t = {max(self.stamp_ns, 0) * 1e-9:.3f} s ({at}): '
                f'{RESUME_HINT}')


class Outputs:
    """What the loop does to the world; every method a no-op here (override what you need).

    command: answer `role` for period `stamp_ns` with `force` (cache it: a re-announced state gets
    it again); observer is the robot's AxisObserver after this period (for /motion/<role>), None
    when only the command is sent (e-stop answers). cache_command: change the cached answer
    without sending it. zero_force: an unstamped (stamp 0) zero force, outside the lockstep.
    event(kind, message): a log line; kinds: mode, hold, hold_realtime, heard_again, limit,
    stall, resumed, watchdog, period_mismatch (one log call site each: throttling is per site).
    """

    def command(self, role: str, stamp_ns: int, force, observer) -> None:
        pass

    def cache_command(self, role: str, stamp_ns: int, force) -> None:
        pass

    def zero_force(self, role: str) -> None:
        pass

    def virtual_leader(self, stamp_ns: int, position, velocity, force) -> None:
        pass

    def status_changed(self) -> None:
        pass

    def replay_feedback(self, replay) -> None:
        """Every feedback_periods of a running replay (the caller may cancel_replay() here)."""

    def replay_ended(self, outcome: str) -> None:
        """'done', 'cancelled' or 'interrupted'."""

    def event(self, kind: str, message: str) -> None:
        pass


class ControlLoop:
    """The bilateral controller's logic around the law; see the module docstring."""

    def __init__(self, law: BilateralController, robots=ROLES, sync_mode: str = 'lockstep', *,
                 watchdog_periods: int = 5000, hold_timeout: float = 0.05,
                 stall_timeout: float = 1.0, ready_periods: int = 10, sync_duration: float = 1.0,
                 ease_out_lift: float = 0.01, replay_limits: TrajectoryLimits | None = None,
                 state_names: Mapping[str, str] | None = None, outputs: Outputs | None = None):
        if sync_mode not in ('lockstep', 'realtime'):
            raise ValueError(f"sync_mode must be 'lockstep' or 'realtime', not {sync_mode!r}")
        self.law = law
        self.config = law.config
        self.robots = tuple(robots)
        self.sync_mode = sync_mode
        self.watchdog_periods = watchdog_periods      # [periods]
        self.hold_timeout = hold_timeout              # [s] steady clock
        self.stall_timeout = stall_timeout            # [s] steady clock
        self.ready_periods = ready_periods            # [periods]
        self.sync_duration = sync_duration            # [s]
        self.ease_out_lift = ease_out_lift            # [m]
        c = self.config
        self.replay_limits = replay_limits or TrajectoryLimits(c.workspace_min, c.workspace_max)
        #: how the robots' states are named in messages (their topics over ROS)
        self.state_names = dict(state_names or {r: f'{r}/state' for r in ROLES})
        self.out = outputs or Outputs()

        self.mode = IDLE
        self.period_ns = int(round(c.period * 1e9))
        self.replay = None                # the running ReplayPlan
        self.replay_cancelled = False
        self.feedback_periods = max(1, int(round(0.05 / c.period)))  # 20 Hz feedback
        self.pending = {role: None for role in ROLES}     # newest unanswered (stamp, position)
        self.pending_since = {role: None for role in ROLES}
        self.last_state_wall = {role: None for role in ROLES}
        self.last_stamp = {role: -1 for role in ROLES}    # answered; its command is cached
        self.periods_answered = 0         # lockstep periods answered since start (all robots)
        self.stalled = ''                 # what a stalled loop waits for
        self.period_mismatch_logged = False
        self.limit_hits = 0
        self.holding = ()                 # bilateral: the silent robots while both get zero force
        self.hold_since = 0.0
        self.hold_count = 0               # holds begun since start
        self.hold_sent = set()            # the robots sent zero force in this hold
        self.latch: EStopLatch | None = None   # a latched e-stop: no mode until resume()

    # --- modes -------------------------------------------------------------------------------
    @property
    def estopped(self) -> bool:
        """Zero force to every robot: an e-stop (latched, or resumed and no mode asked for
        since) or a period mismatch."""
        return not self.law.enabled

    def stopped_reason(self) -> str:
        """Why nothing may drive the robots now ('' when something may), with what ends it."""
        if self.latch is not None:
            return self.latch.reason()
        if self.period_mismatch_logged and self.estopped:
            return ("zero force after a control period mismatch: set the robots' control_period "
                    "to the controller's and restart")
        if self.estopped:
            return 'e-stop released, zero force until a mode is set: `mo2mo mode bilateral`'
        return ''

    def set_mode(self, mode: str) -> None:
        if mode == BILATERAL and self.mode != BILATERAL:
            self.law.start_sync(self.sync_duration)
        if mode != self.mode:
            self.out.event('mode', f'mode {self.mode} -> {mode}')
        self.mode = mode
        self.out.status_changed()

    def request_mode(self, mode: str) -> tuple[bool, str]:
        """An operator's mode request (idle or bilateral): (accepted, why); refused while an
        e-stop is latched (resume() first), else it ends an e-stop's zero force."""
        if self.latch is not None:
            return False, self.latch.reason()
        if mode not in (IDLE, BILATERAL):
            return False, (f"unknown mode {mode!r}: use '{IDLE}' or '{BILATERAL}' "
                           '(motion copy runs through the ~/replay action)')
        if mode == BILATERAL and 'leader' not in self.robots:
            return False, 'bilateral mode needs the leader (parameter robots)'
        if self.replay is not None:
            return False, 'a replay is running: cancel it first'
        self.law.enabled = True
        self.set_mode(mode)
        return True, f'mode {self.mode}'

    def zero_force_all(self) -> None:
        """Zero actuator force to every robot at once, outside the lockstep (stamp 0)."""
        for role in self.robots:
            self.out.zero_force(role)

    def resume(self, now: float | None = None) -> tuple[bool, str]:
        """The explicit resume: the latch ends (zero force until a mode is requested)."""
        latch, self.latch = self.latch, None
        if latch is None:
            return True, 'no e-stop latched'
        now = time.monotonic() if now is None else now
        message = (f'e-stop released after {now - latch.steady:.1f} s: zero force, idle until '
                   '~/set_mode')
        self.out.event('mode', message)
        self.out.status_changed()
        return True, message

    def estop(self, now: float | None = None, wall: float | None = None) -> EStopLatch:
        """Zero force, idle, latched until resume(); the latch (the first e-stop's, when
        latched already)."""
        if self.latch is None:
            self.latch = EStopLatch(max(self.last_stamp.values()),
                                    time.time() if wall is None else wall,
                                    time.monotonic() if now is None else now)
        self.law.enabled = False
        self.interrupt_replay()
        self.set_mode(IDLE)
        # a re-announced state gets its period's answer again: from now on that is zero force
        for role in ROLES:
            if self.last_stamp[role] >= 0:
                self.out.cache_command(role, self.last_stamp[role], np.zeros(3))
        # a robot whose state waits for its partner's (lockstep) is answered now, with zero
        # force: lockstep robots ignore the stamp-0 command below, they apply their period's
        for role in self.robots:
            if self.pending[role] is not None:
                stamp = self.pending[role][0]
                self.out.command(role, stamp, np.zeros(3), None)
                self.pending[role] = None
                self.last_stamp[role] = stamp
        self.zero_force_all()
        self.out.status_changed()
        return self.latch

    # --- states in, commands out -------------------------------------------------------------
    def receive(self, role: str, stamp: int, position, now: float) -> str:
        """One robot's state at steady time now [s]: 'repeat' (the last answered period again:
        re-send its cached answer), 'old' (dropped) or 'new' (answered when the period is
        complete: at once in realtime)."""
        self.last_state_wall[role] = now
        if stamp == self.last_stamp[role]:
            return 'repeat'
        if stamp < self.last_stamp[role]:
            return 'old'  # a late duplicate of a period answered already
        if self.pending[role] is None or self.pending[role][0] != stamp:
            self.pending_since[role] = now
        self.pending[role] = (stamp, position)
        if self.sync_mode == 'realtime':
            self.step_realtime(role, now)
        else:
            self.step_lockstep()
        return 'new'

    def update(self, t_ns: int, positions: Mapping[str, np.ndarray], now: float) -> None:
        """One control period t [ns] of the robots in `positions` (encoder positions [m] of the
        same instant), as a loop owner calls it: the answers go to outputs.command, in order.
        The period dt = t - the last answered t must be the controller's (checked)."""
        for role in self.robots:
            self.receive(role, t_ns, positions[role], now)

    def step_lockstep(self) -> None:
        """Answer period k once every robot's state for k is in; robots behind catch up first."""
        pending = [self.pending[r] for r in self.robots]
        if any(p is None for p in pending):
            return
        stamps = [p[0] for p in pending]
        newest = max(stamps)
        if min(stamps) != newest:
            # the robots are at different periods (one started or was paused later): answer the
            # ones behind alone, as in idle, until all are at the same period
            for role, stamp in zip(self.robots, stamps):
                if stamp < newest:
                    self.send(role, stamp, self.law.step_idle(role, self.pending[role][1]))
            return
        self.check_period(newest)
        positions = {r: self.pending[r][1] for r in self.robots}
        if self.mode == BILATERAL:
            taus = dict(zip(ROLES, self.law.step_bilateral(positions['leader'],
                                                           positions['follower'])))
            self.log_limits()
        else:
            taus = {r: self.law.step_idle(r, positions[r]) for r in self.robots if r != 'follower'}
            taus['follower'] = self.step_follower(newest, positions['follower'])
        for role in self.robots:
            self.send(role, newest, taus[role])
        self.periods_answered += 1
        if self.stalled or self.periods_answered == self.ready_periods:
            if self.stalled:
                self.out.event('resumed', 'lockstep running again')  # (client.watch.RESUME_MARK)
            self.stalled = ''
            self.out.status_changed()

    def step_realtime(self, role: str, now: float) -> None:
        """Real-time robots step on their own clocks: answer each state as it comes (in
        bilateral mode with zero force while the partner is silent: hold_timeout)."""
        stamp, position = self.pending[role]
        if self.mode == BILATERAL and self.silent_robots(now):
            tau = self.law.step_released(role, position)
        elif self.mode == BILATERAL:
            tau = self.law.step_bilateral_one(role, position)
            self.log_limits()
        elif role == 'follower':
            tau = self.step_follower(stamp, position)
        else:
            tau = self.law.step_idle(role, position)
        self.send(role, stamp, tau)
        self.periods_answered += role == 'follower'
        if self.periods_answered == self.ready_periods:
            self.out.status_changed()

    def step_follower(self, stamp: int, position) -> np.ndarray:
        """The follower outside bilateral mode: the replay's virtual leader, or idle."""
        replay = self.replay
        if self.mode != MOTION_COPY or replay is None or replay.done:
            return self.law.step_idle('follower', position)
        if replay.in_trajectory:   # the saved trajectory, as the plan has it
            self.out.virtual_leader(stamp, *replay.sample())
        limits = self.replay_limits
        p, v, f = replay.limited_sample(limits.max_speed, self.config.period)
        tau = self.law.step_motion_copy(position, p, v, f, envelope=limits)
        replay.enveloped_periods += self.law.last_saturation.envelope
        replay.record_error(self.law.follower.position, self.law.follower.external_force)
        replay.advance()
        self.log_limits()
        self.advance_replay(replay)
        return tau

    def send(self, role: str, stamp_ns: int, force) -> None:
        self.out.command(role, stamp_ns, force, self.law.observer(role))
        self.pending[role] = None
        self.last_stamp[role] = stamp_ns

    def check_period(self, stamp: int) -> None:
        """The robots' control period is theirs to set; it must be the controller's."""
        last = self.last_stamp['follower']
        if last < 0 or stamp - last == self.period_ns or self.period_mismatch_logged:
            return
        self.period_mismatch_logged = True
        self.interrupt_replay()
        self.set_mode(IDLE)
        # the observers and gains assume the period: do not drive. Last, so that whoever sees the
        # controller stopped (estopped, from another thread) sees it idle as well
        self.law.enabled = False
        self.out.event('period_mismatch',
                       f'state stamps advance by {(stamp - last) * 1e-6:g} ms but the controller '
                       f'period is {self.config.period * 1e3:g} ms: zero force, idle. Set the '
                       "robots' control_period to the controller's period and restart")

    def log_limits(self) -> None:
        sat = self.law.last_saturation
        if sat.force or sat.workspace or sat.envelope:
            self.limit_hits += 1
            what = ' and '.join(w for w, hit in (('force', sat.force), ('workspace', sat.workspace),
                                                 ('replay envelope', sat.envelope)) if hit)
            self.out.event('limit', f'{what} limit hit: command saturated '
                                    f'({self.limit_hits} periods so far)')

    # --- status, stall, hold, watchdog -------------------------------------------------------
    def waiting_for(self) -> str:
        """What the loop waits for, '' when it has all it needs."""
        missing = [r for r in self.robots if self.last_state_wall[r] is None]
        if missing:
            return ' and '.join(f'the first {self.state_names[r]}' for r in missing)
        if self.sync_mode == 'lockstep' and any(self.pending[r] is not None for r in self.robots):
            waiting = [r for r in self.robots if self.pending[r] is None]
            stamp = max(p[0] for p in self.pending.values() if p is not None)
            return ' and '.join(f'{self.state_names[r]} stamped {stamp * 1e-9:.3f} s '
                                f'(last answered {self.last_stamp[r] * 1e-9:.3f} s)'
                                for r in waiting)
        return ''

    @property
    def ready(self) -> bool:
        return self.periods_answered >= self.ready_periods and not self.stalled

    def check_stall(self, now: float) -> None:
        """A robot's state has waited stall_timeout for a partner that went silent: say which.

        A partner that keeps re-announcing a period answered already is waiting for something
        else (its hand input, a pause): that robot reports its own stall."""
        if self.sync_mode != 'lockstep' or self.stalled or not self.periods_answered:
            return
        since = [self.pending_since[r] for r in self.robots if self.pending[r] is not None]
        silent = [r for r in self.robots if self.pending[r] is None
                  and now - self.last_state_wall[r] >= self.stall_timeout]
        if not since or not silent or now - min(since) < self.stall_timeout:
            return
        self.stalled = self.waiting_for()
        self.out.event('stall', f'lockstep stalled for {now - min(since):.1f} s: waiting for '
                                f'{self.stalled}')
        self.out.status_changed()

    def silent_robots(self, now: float) -> list[str]:
        """The robots heard from before whose state is older than hold_timeout (steady clock)."""
        return [r for r in self.robots if self.last_state_wall[r] is not None
                and now - self.last_state_wall[r] > self.hold_timeout]

    def check_hold(self, now: float) -> None:
        """Bilateral: zero force to both robots as soon as one falls silent for hold_timeout,
        as a drive does when its partner's data is stale; the law goes on when it is heard
        again. Lockstep robots wait for the silent one anyway (nothing moves) and ignore the
        command: it is stamped 0, which is no period of theirs once period 0 is answered (until
        then it is not sent)."""
        silent = tuple(self.silent_robots(now)) if self.mode == BILATERAL else ()
        if silent and not self.holding:
            self.hold_since = now
            self.hold_count += 1
            self.hold_sent = set()
            gap = max(now - self.last_state_wall[r] for r in silent)
            message = (f'no state from {", ".join(silent)} for {gap * 1e3:.0f} ms (hold_timeout '
                       f'{self.hold_timeout * 1e3:g} ms): zero force until it is heard again')
            # in lockstep a busy machine looks the same and nothing moves meanwhile: a stall
            # persisting is warned of later (kind 'hold': info; 'hold_realtime': a warning)
            self.out.event('hold' if self.sync_mode == 'lockstep' else 'hold_realtime', message)
        elif self.holding and not silent and self.mode == BILATERAL:
            self.out.event('heard_again', f'{", ".join(self.holding)} heard again after '
                                          f'{now - self.hold_since:.2f} s: bilateral control goes on')
        self.holding = silent
        for role in self.robots if silent else ():
            if role not in self.hold_sent and (self.sync_mode == 'realtime'
                                               or self.last_stamp[role] > 0):
                self.out.zero_force(role)
                self.hold_sent.add(role)

    def check_watchdog(self, now: float) -> None:
        """No state from a robot the mode needs for watchdog_periods x period: zero force, idle."""
        if self.mode == IDLE:
            return
        needed = ('follower',) if self.mode == MOTION_COPY else self.robots
        limit = self.watchdog_periods * self.config.period
        stale = [r for r in needed
                 if self.last_state_wall[r] is not None and now - self.last_state_wall[r] > limit]
        if not stale:
            return
        gap = max(now - self.last_state_wall[r] for r in stale)
        self.out.event('watchdog', f'no state from {", ".join(stale)} for {gap * 1e3:.0f} ms '
                                   f'(limit {limit * 1e3:g} ms): zero force, idle')
        self.interrupt_replay()
        self.set_mode(IDLE)
        self.zero_force_all()

    def tick(self, now: float) -> None:
        """The steady-clock checks, every SAFETY_TICK s: stall, status, hold, watchdog."""
        self.check_stall(now)
        self.out.status_changed()
        self.check_hold(now)
        self.check_watchdog(now)

    # --- replay ------------------------------------------------------------------------------
    def start_replay(self, plan) -> None:
        """Run a validated replay.ReplayPlan from the next follower period (motion copy)."""
        self.replay = plan
        self.replay_cancelled = False
        self.set_mode(MOTION_COPY)

    def cancel_replay(self) -> None:
        """Ease out from where the follower is, lift, rest (once; then the plan ends 'cancelled')."""
        if self.replay is not None and not self.replay_cancelled:
            self.replay_cancelled = True
            self.replay.abort_from(self.law.follower.position, self.config.period,
                                   self.ease_out_lift, 0.3, limits=self.replay_limits)

    def interrupt_replay(self) -> None:
        replay = self.replay
        if replay is not None:
            replay.interrupt()
            self.finish_replay('interrupted')

    def advance_replay(self, replay) -> None:
        """Per-period bookkeeping of a running replay: feedback, cancel, completion."""
        if replay.index % self.feedback_periods == 0:
            self.out.replay_feedback(replay)
        if replay.done:
            self.set_mode(IDLE)
            self.finish_replay('cancelled' if self.replay_cancelled else 'done')

    def finish_replay(self, outcome: str) -> None:
        if self.replay is None:
            return
        self.replay = None
        self.out.replay_ended(outcome)
