"""Stop signals held until the end of a section: raised once, at the outermost release, never lost."""

import signal

import pytest

from fcstack.core import interrupts


def test_a_signal_outside_any_section_interrupts_at_once():
    with pytest.raises(KeyboardInterrupt):
        interrupts.handler(signal.SIGINT, None)


def test_a_signal_in_a_section_lets_it_finish_and_is_raised_by_the_outermost_release():
    done = []
    with pytest.raises(KeyboardInterrupt):
        interrupts.hold()
        try:
            interrupts.hold()
            try:
                interrupts.handler(signal.SIGTERM, None)  # arrives halfway through the inner section
                done.append("inner")
            finally:
                interrupts.release()  # not the outermost: the section goes on
            done.append("outer")
        finally:
            interrupts.release()
    assert done == ["inner", "outer"]
    assert not interrupts.holding()
    interrupts.hold()  # the stop was raised once: the next section is not interrupted by it
    interrupts.release()


def test_the_handler_is_what_the_command_line_installs():
    from fcstack.cli import main  # noqa: F401  (installing happens in main; the handler is the module's)

    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    try:
        with pytest.raises(SystemExit):
            main(["--help"])
        assert signal.getsignal(signal.SIGTERM) is interrupts.handler
        assert signal.getsignal(signal.SIGINT) is interrupts.handler
    finally:
        signal.signal(signal.SIGTERM, before[0])
        signal.signal(signal.SIGINT, before[1])
