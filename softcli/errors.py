"""Errors a user can cause or meet, each with the exit code of docs/interfaces.md."""


class SoftcliError(Exception):
    """Base: the message is one human line; `exit_code` is what the CLI returns."""

    exit_code = 1


class InputError(SoftcliError, ValueError):
    """Bad input: a value outside what is allowed (exit 2)."""

    exit_code = 2


class InfeasibleError(SoftcliError):
    """A well-formed request the robot cannot satisfy, e.g. an unreachable target (exit 3)."""

    exit_code = 3


class HardwareError(SoftcliError):
    """A device fault: lost port, timeout, corrupted reply (exit 4)."""

    exit_code = 4


class DeviceTimeout(HardwareError):
    """A device did not answer within its timeout (stalled, unplugged, wrong baud rate)."""


class DeviceLost(HardwareError):
    """The port vanished or failed (pyserial's SerialException, EOF on a pty)."""


class ProtocolError(HardwareError):
    """A reply that cannot be trusted: CRC mismatch, malformed frame, ERRORxx from the device."""


class ToolMissing(HardwareError):
    """The tracked tool is missing, disabled or out of the measurement volume for too long."""


class ControllerDiverged(SoftcliError):
    """The run's supervisor saw the closed loop diverge (tip error growing over its window, a
    pressure pinned at a bound, an estimate at its bound, the tip held beyond spring_error_mm from the
    commanded spring's pose under the known load) and stopped the run (exit 5): vented,
    the data kept, `status: interrupted` with the reason."""

    exit_code = 5


def note(msg: str, logger: str = "softcli") -> None:
    """An informational line for the user: through the CLI's logging (so `-q` hides it and run.log
    keeps it) when the CLI has configured the "softcli" logger, else on stderr as "softcli: msg"."""
    import logging
    import sys

    if logging.getLogger("softcli").handlers:
        logging.getLogger(logger).info(msg)
    else:
        print(f"softcli: {msg}", file=sys.stderr, flush=True)
