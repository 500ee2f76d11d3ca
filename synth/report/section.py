"""A section of the report: the hook that studies and optional tables use to add content."""

from __future__ import annotations

import re
from dataclasses import dataclass

from synth.errors import ParameterError

__all__ = ["ReportSection"]


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "section"


@dataclass(frozen=True, slots=True)
class ReportSection:
    """An extra section appended to the report (the hook for studies).

    Parameters
    ----------
    title : str
        Section heading.
    markdown : str
        Body in Markdown (tables, lists, code, emphasis).
    images : tuple of (str, str)
        ``(file name in the output folder, caption)`` pairs; the files must already exist there
        when :func:`write_report` runs.
    id : str, optional
        HTML anchor of the section (default: made from the title).
    """

    title: str
    markdown: str
    images: tuple[tuple[str, str], ...] = ()
    id: str = ""

    def __post_init__(self) -> None:
        if not self.title.strip():
            raise ParameterError("a report section needs a title.")
        for item in self.images:
            if len(item) != 2 or "/" in item[0] or "\\" in item[0]:
                raise ParameterError(
                    f"section images are (file name, caption) pairs in the output folder, "
                    f"got {item!r}."
                )
        object.__setattr__(self, "images", tuple(tuple(i) for i in self.images))
        if not self.id:
            object.__setattr__(self, "id", _slug(self.title))
