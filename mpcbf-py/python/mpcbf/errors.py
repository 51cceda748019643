"""The exceptions mpcbf raises. Every one is an :class:`MpcbfError` with a
stable ``code``: a spec's diagnostics keep the CLI's codes (``E0301``,
``E1004``, ...; docs/errors.md), and the other failures have the codes
listed in docs/python.md (``io``, ``certificate-stale``, ``settings``, ...).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional


@dataclass(frozen=True)
class Diagnostic:
    """One error in a spec, located."""

    code: str
    """Its stable code, e.g. ``E0301``."""
    message: str
    """The headline."""
    line: int
    """1-based line of its primary span."""
    column: int
    """1-based column of its primary span."""
    hint: Optional[str]
    """What to do about it, if the compiler knows."""


class MpcbfError(Exception):
    """The base of every mpcbf exception.

    Attributes:
        code: the stable code of the failure.
        message: what went wrong, in one paragraph.
    """

    def __init__(self, code: str = "", message: str = "", **_: object) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


class _Located(MpcbfError):
    """A failure located in the spec: one or more diagnostics."""

    def __init__(
        self,
        errors: list[dict] | None = None,
        file: str = "",
        rendered: str = "",
        code: str = "",
        message: str = "",
    ) -> None:
        diags = [Diagnostic(**e) for e in (errors or [])]
        first = diags[0] if diags else None
        super().__init__(
            code=first.code if first else code,
            message=first.message if first else message,
        )
        self.errors: list[Diagnostic] = diags
        """Every diagnostic, in source order (the first is ``code``'s)."""
        self.file = file
        """The file name the diagnostics refer to."""
        self.rendered = rendered or message
        """The CLI's rendering: source lines, labels and hints."""
        self.line: Optional[int] = first.line if first else None
        self.column: Optional[int] = first.column if first else None
        self.hint: Optional[str] = first.hint if first else None

    def __str__(self) -> str:
        return self.rendered or self.message


class SpecError(_Located, ValueError):
    """The spec has errors (what ``mpcbf-gen check`` reports).

    ``code``, ``message``, ``line``, ``column`` and ``hint`` are the first
    error's; ``errors`` holds them all and ``rendered`` the CLI's text.
    """


class SynthesisError(_Located):
    """No verified set for one or more fixed points (codes E1001 to E1007),
    located at each point's entry in the spec like ``SpecError``."""


class CertificateError(MpcbfError):
    """The certificate cannot be used: unreadable (``certificate-read``),
    edited or corrupted (``certificate-tampered``), made for another
    version of the spec (``certificate-stale``) or absent
    (``certificate-missing``)."""


class ArgumentError(MpcbfError, ValueError):
    """An argument is out of range, of the wrong length or unknown
    (``argument``)."""


class SettingsError(MpcbfError, ValueError):
    """A controller setting is out of range (``settings``)."""


class PlantError(MpcbfError, ValueError):
    """The plant asked for does not exist for this spec (``plant``), e.g.
    ``plant="continuous"`` for discrete-time dynamics."""


class GenerateError(MpcbfError):
    """The crate could not be written (``generate``): the directory holds
    files mpcbf did not write."""


class MpcbfIOError(MpcbfError, OSError):
    """A file could not be read or written (``io``)."""


__all__ = [
    "Diagnostic",
    "MpcbfError",
    "SpecError",
    "SynthesisError",
    "CertificateError",
    "ArgumentError",
    "SettingsError",
    "PlantError",
    "GenerateError",
    "MpcbfIOError",
]
