"""When data is too old to act on: the nodes' watchdogs, without ROS.

* :class:`Watchdog`: when ``motion_command``'s input (pose, obstacle data) is too old to act on.
* :class:`StaleRows`: which control cycles ``motion_command`` missed, so that the log flags them
  as rows.
* :class:`CommandWatchdog`: when the velocity command is too old, the independent safety stop
  (``command_watchdog`` node, the analogue of Nav2 collision_monitor's ``source_timeout``).

Times are seconds of the node's clock (sim time under ``use_sim_time``), and of wall time where
said. Plain Python: the ``command_watchdog`` node loads none of the control stack for it.
"""

from __future__ import annotations


class Watchdog:
    """Stale-input detection: stale when no control cycle completed within ``stale_cycles``
    periods (a cycle completes when a pose and its obstacle data are in, so a silent pose
    source and a silent obstacle detector look alike here; the node names which one).

    Times are the node's clock (sim time under ``use_sim_time``). At a cycle boundary the last
    cycle is about one period old; ``stale_cycles`` periods without one means that many missed
    cycles. The half-period slack absorbs transport jitter around the boundary.
    """

    def __init__(self, period_s: float, stale_cycles: int) -> None:
        self.limit_s = (stale_cycles - 0.5) * period_s
        self.last_cycle_s: float | None = None

    def cycle_done(self, now_s: float) -> None:
        self.last_cycle_s = now_s

    def stale(self, now_s: float) -> float | None:
        """Seconds since the last cycle when that is too long, else ``None`` (also before the
        first cycle: nothing was commanded yet, the rover stands still)."""
        if self.last_cycle_s is None:
            return None
        age = now_s - self.last_cycle_s
        return age if age > self.limit_s else None


class StaleRows:
    """The control cycles a node missed, as instants to log as flagged rows (never a gap).

    Rows sit one period apart from the last row; an instant is missed once half a period has
    passed after it without a cycle (its pose is overdue), so the instants come out the same
    whether they are found by a timer or by the next cycle, in any order.
    """

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.last_row_s: float | None = None

    def missed(self, now_s: float) -> list[float]:
        """Instants up to ``now_s`` that no row covers (each returned once)."""
        if self.last_row_s is None:
            return []  # nothing was commanded yet: nothing is missing
        instants = []
        while now_s >= self.last_row_s + 1.5 * self.period_s - 1e-9:
            self.last_row_s = round(self.last_row_s + self.period_s, 9)
            instants.append(self.last_row_s)
        return instants

    def row(self, time_s: float) -> None:
        """A cycle's row was written at ``time_s``."""
        self.last_row_s = time_s


ZERO_REPEAT_S = 0.1
"""While the command stays stale the watchdog repeats its zero Twist this often (s, sim time): a
lost stop (best-effort transport, a bridge restart) is made good within 0.1 s."""


class CommandWatchdog:
    """The safety stage independent of the controller: stale when no fresh velocity command
    arrived within ``period_s + grace_s`` (sim time); a zero Twist is due once that verdict has
    held for ``delivery_s`` of wall time, and again every :data:`ZERO_REPEAT_S` while it stays
    stale. Before the first command nothing is due (the rover has never moved). A clock that goes
    backwards (a simulation reset) starts afresh.

    Why a wall-time confirmation: the clock and the commands reach the watchdog on different
    topics from different publishers, so a clock can arrive before a command published earlier.
    Under lockstep the clock jumps a period as soon as the sim has the cycle's command; read
    before the watchdog has that same command, it would make a fresh controller look stale.
    Anything published before the clock reading has arrived within ``delivery_s`` (the machine's
    delivery bound), so a verdict that survives it is about a silent controller.
    """

    def __init__(self, period_s: float, grace_s: float, delivery_s: float) -> None:
        if not (period_s > 0 and 0 <= grace_s < period_s):
            raise ValueError(f"command watchdog: need period > 0 and 0 <= grace < period, got {period_s}, {grace_s}")
        if not 0 <= delivery_s < period_s:
            raise ValueError(f"command watchdog: need 0 <= delivery < period, got {delivery_s}")
        self.limit_s = period_s + grace_s
        self.delivery_s = delivery_s
        self.last_fresh_s: float | None = None
        self.last_zero_s: float | None = None
        self.stale_since_wall_s: float | None = None
        self.stops = 0

    def fresh(self, now_s: float) -> None:
        """A command from the controller arrived at ``now_s``."""
        self.last_fresh_s, self.last_zero_s, self.stale_since_wall_s = now_s, None, None

    def stale_for(self, now_s: float) -> float | None:
        """Seconds since the last fresh command when that is at least the limit, else None."""
        if self.last_fresh_s is None:
            return None
        if now_s < self.last_fresh_s:  # the clock went back: a reset, nothing is stale
            self.last_fresh_s = self.last_zero_s = self.stale_since_wall_s = None
            return None
        age = now_s - self.last_fresh_s
        return age if age >= self.limit_s - 1e-9 else None

    def zero_due(self, now_s: float, wall_s: float) -> bool:
        """Whether to publish a zero Twist at sim time ``now_s``, wall time ``wall_s`` (both s;
        recorded as published)."""
        if self.stale_for(now_s) is None:
            self.stale_since_wall_s = None
            return False
        if self.stale_since_wall_s is None:
            self.stale_since_wall_s = wall_s
        if self.last_zero_s is None and wall_s - self.stale_since_wall_s < self.delivery_s - 1e-9:
            return False
        if self.last_zero_s is not None and now_s - self.last_zero_s < ZERO_REPEAT_S - 1e-9:
            return False
        if self.last_zero_s is None:
            self.stops += 1
        self.last_zero_s = now_s
        return True
