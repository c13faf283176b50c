"""Arms made to fail in a given way, for the tests of what runs on them."""


def interrupted_as_it_starts(arm):
    """``arm``, its ``start`` raising KeyboardInterrupt once it runs, as a Ctrl-C the
    driver deferred during START is raised when the handshake is done."""
    started = arm.start

    def start_then_interrupt():
        started()
        raise KeyboardInterrupt

    arm.start = start_then_interrupt
    return arm
