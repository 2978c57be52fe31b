"""hwcomm's managed life (rclpy.lifecycle, as ros2_control's hardware components and Nav2's
servers): the transitions through ``hwcomm/change_state`` (``ros2 lifecycle set``).

- **configure**: the parameters are checked (at declaration, already) and the CAN bus is
  opened (its writer retries until it works);
- **activate**: the cycle starts, from rest: commands are taken and setpoints go out;
- **deactivate**: commands are refused; the wheels brake to rest through the limiter,
  then hwcomm holds zero (zero setpoints every cycle, nothing on ``cmd_vel_executed``, so
  that the agent, its feedback gone, sends nothing);
- **cleanup**, **shutdown**: the cycle stops, a motors-off frame goes out and the bus is
  closed.

``autostart: true`` (the default) configures and activates at start-up, so ``ros2 run``
and the launch file work as without a lifecycle manager. Diagnostics and the log say the
state.
"""
from __future__ import annotations

from rclpy.lifecycle import TransitionCallbackReturn

#: m/s, rad/s: below this (executed) a deactivated hwcomm counts the wheels at rest
AT_REST = 1e-3


class HwcommLifecycle:
    """The transition callbacks of :class:`~cambada_motion.nodes.hwcomm.HwcommNode`."""

    #: 'unconfigured', 'inactive', 'active' or 'finalized'
    lifecycle = 'unconfigured'

    @property
    def taking_commands(self) -> bool:
        return self.lifecycle == 'active'

    @property
    def publishing_executed(self) -> bool:
        """Active, or inactive while still braking to rest."""
        if self.lifecycle == 'active':
            return True
        out = self.last_output
        return self.lifecycle == 'inactive' and out is not None and \
            max(map(abs, out.executed)) > AT_REST

    def _say(self, state: str, what: str) -> None:
        self.lifecycle = state
        self.get_logger().info(f'lifecycle: {state} ({what})')

    def on_configure(self, state) -> TransitionCallbackReturn:
        self._open_bus()
        self._say('inactive', 'configured: CAN bus opened; activate to drive')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        self.cycle.drop_inputs()        # no command from before: a fresh one drives
        self._restart_timer()
        self._say('active', 'taking commands, sending setpoints')
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self.cycle.drop_inputs()        # the limiter brakes to zero, then zero is held
        self._say('inactive', 'commands refused; braking to rest, then holding zero')
        return TransitionCallbackReturn.SUCCESS

    def _stop_output(self) -> None:
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        if self.bus is not None:
            self.bus.close(self._now())   # a motors-off frame first
            self.bus = None

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._stop_output()
        self._say('unconfigured', 'motors off, CAN bus closed')
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        self._stop_output()
        self._say('finalized', 'motors off, CAN bus closed')
        return TransitionCallbackReturn.SUCCESS

    def start_life(self, autostart: bool) -> None:
        """At the end of the constructor: configure and activate with ``autostart``."""
        if autostart:
            self.trigger_configure()
            self.trigger_activate()
        else:
            self.get_logger().info('lifecycle: unconfigured (autostart: false): waiting for '
                                   '`ros2 lifecycle set <node> configure`, then activate')
