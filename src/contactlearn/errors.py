"""Domain errors. Only the CLI catches them and turns them into exit codes."""

from __future__ import annotations


class ContactLearnError(Exception):
    """Base class of every error contactlearn raises on bad input or a failed stage."""


class DemoFormatError(ContactLearnError):
    """A demonstration file or array does not have the expected content."""


class CameraFormatError(ContactLearnError):
    """A camera file does not have the expected format, version or fields."""


class ModelFormatError(ContactLearnError):
    """A task-model file is of another format, a newer version, or has a bad field."""


class FitError(ContactLearnError):
    """Segmentation or constraint fitting cannot proceed (too few frames, unknown type, ...)."""


class BagFormatError(ContactLearnError):
    """A recording lacks the topics or frames asked for, or cannot be read."""


class OutputError(ContactLearnError):
    """An output cannot be written there (a folder, a parent that is a file, no permission)."""


class CalibrationError(ContactLearnError):
    """Camera calibration cannot proceed: a bad board spec, no board found, mismatched inputs."""


class ImageFormatError(ContactLearnError):
    """An image, an image folder or an image topic is not what was expected (encoding, size)."""


class DetectorFormatError(ContactLearnError):
    """A keypoint-detector file (weights or settings) is of another format or version."""
