"""The link to the PUMA's VAL-II controller in ALTER mode (§3.1, §5).

:mod:`labkit.alter.protocol` is the wire format: framed messages with sequence numbers
and CRC-16, in the style of VAL-II's DDCMP supervisor link, kept in one module so that
a lab with the real controller replaces only it. :mod:`labkit.alter.emulator` is the
controller's side, emulated on a virtual clock: six cartesian axes through the exact
low-level model, with seeded faults. :mod:`labkit.alter.limits` is the PC side's safety:
what a controller asks for, limited (speed, acceleration, workspace box, vision
watchdog) before anything is sent. :mod:`labkit.alter.driver` is the PC side's T1
cycle: :class:`~labkit.alter.driver.AlterDriver` over a link (the emulator in-process on
a virtual clock, :class:`~labkit.alter.driver.InProcessLink`), counting what the link
does wrong and leaving ALTER on every way out.
"""

#: The environment variable that names the robot's port, for ``python -m labkit run`` and
#: the live-experiment notebook (read there explicitly, never by ``open_arm``).
PORT_VARIABLE = "LABKIT_PORT"
