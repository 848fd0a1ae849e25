"""Typed exceptions with messages a user can act on. Only the CLI turns them into exit codes."""


class BatchLfdError(Exception):
    """Base class: the message is one line that names the file, field or cause."""


class ScenarioError(BatchLfdError):
    """A scenario file is malformed, names an unknown cube or is physically impossible."""


class RecordingError(BatchLfdError):
    """A demonstration recording is malformed (names file, line and field)."""


class RecognitionError(BatchLfdError):
    """A demonstration contains no complete, recognisable skill."""


class DomainError(BatchLfdError):
    """A domain file cannot be read or does not fit the batchlfd predicates."""


class PlanningError(BatchLfdError):
    """The planner could not be run (missing engine, Java, bad problem)."""


class DeviceError(BatchLfdError):
    """The requested Warp device is not available."""


class UsageError(BatchLfdError):
    """A command-line argument has a value the command cannot use (exit code 2)."""


class RobotError(BatchLfdError):
    """A robot table or its description is missing, malformed or unusable for the skills."""
