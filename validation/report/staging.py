"""Where a report is written: a sibling temporary folder, renamed into place when complete.

The folder is checked before any work starts (a file in the way, a folder that holds someone
else's files, a parent that cannot be written), so a run never finds out at its end that its
report has nowhere to go; a run that fails half-way (a full disk, Ctrl-C) leaves the previous
report exactly as it was, never a mix of the old run's pages and the new run's images.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

# What a report folder holds (write_report and validate --cost): a folder holding only these is a
# previous report, and may be replaced.
REPORT_ENTRIES = frozenset({"index.html", "summary.json", "images", "cost"})


class ReportFolderError(ValueError):
    """A report folder that cannot be written as asked: one line naming it."""


def check_report_folder(folder: str | Path) -> Path:
    """The absolute folder, after checking it may be (re)placed: absent, empty, or a previous report; a
    symbolic link is followed to the folder it names (:func:`shading.image_io.real_output_folder`).

    Raises
    ------
    ReportFolderError
        A file in the way, a folder holding other files, a parent that is a file.
    """
    from shadecheck.shading.image_io import real_output_folder

    try:
        out = real_output_folder(folder)  # a link to a folder: written through, never replaced
    except ValueError as exc:
        raise ReportFolderError(str(exc)) from None
    if out.parent == out:
        raise ReportFolderError(f"{folder}: cannot write a report as the root folder")
    if out.exists() and not out.is_dir():
        raise ReportFolderError(f"{folder}: exists and is not a folder")
    if out.is_dir():
        entries = {p.name for p in out.iterdir()}
        if entries and not (entries <= REPORT_ENTRIES and entries & {"index.html", "summary.json"}):
            others = sorted(entries - REPORT_ENTRIES) or sorted(entries)
            raise ReportFolderError(f"{folder}: the folder is not empty and is not a previous report (it holds "
                                    f"{', '.join(others[:3])}{', …' if len(others) > 3 else ''}); give a new "
                                    "or empty folder")
    for above in [out.parent, *out.parent.parents]:
        if above.exists():
            if not above.is_dir():
                raise ReportFolderError(f"{folder}: {above} is not a folder")
            break
    return out


class StagedReport:
    """A report under construction: write into :attr:`folder`, then :meth:`publish` (or :meth:`discard`).

    Creating it checks the target (:func:`check_report_folder`) and makes the temporary folder beside
    it, so a read-only parent or a full disk is found before the run.

    Raises
    ------
    ReportFolderError
    """

    def __init__(self, target: str | Path):
        from shadecheck.shading.folders import make_folders
        from shadecheck.shading.image_io import as_if_created

        self.target = check_report_folder(target)
        self.given = str(target)
        try:
            make_folders(self.target.parent)
            self.folder = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.", suffix=".tmp",
                                                dir=self.target.parent))
            as_if_created(self.folder, directory=True)  # mkdtemp's 0700 would stay with the renamed folder
        except OSError as exc:
            raise ReportFolderError(f"{target}: cannot write a report here: {exc.strerror or exc}") from None

    def publish(self) -> Path:
        """Rename the finished report into place (replacing a previous report); returns the target."""
        out = self.target
        if out.exists():
            check_report_folder(out)  # again: something may have arrived during the run
        if out.exists() and (Path.cwd() == out or out in Path.cwd().parents):
            self._replace_in_place()  # renaming the working folder away would delete it under us
        elif out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))
            os.replace(out, old / out.name)
            os.replace(self.folder, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(self.folder, out)
        return out

    def _replace_in_place(self) -> None:
        old = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.old.", dir=self.target.parent))
        try:
            for name in sorted(REPORT_ENTRIES):
                if (self.target / name).exists():
                    os.replace(self.target / name, old / name)
                if (self.folder / name).exists():
                    os.replace(self.folder / name, self.target / name)
        finally:
            shutil.rmtree(old, ignore_errors=True)
            self.discard()

    def discard(self) -> None:
        """Remove the temporary folder (a failed or interrupted run); the previous report stays."""
        shutil.rmtree(self.folder, ignore_errors=True)
