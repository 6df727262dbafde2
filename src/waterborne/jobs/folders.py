"""Output folders that are always one job's complete output, or left as they were.

A command's output folder (``--out``) is checked *before* the job computes, written as a
sibling temporary folder ``.<name>.tmp-XXXX`` and swapped in whole at the end:

* the folder may be missing, empty, or hold the output of the *same job on the same
  scenario file* (it is then replaced whole: no stale file of the earlier run stays);
* a folder with another job's or another scenario's output, or with files this project
  did not write, is refused (:class:`~waterborne.errors.WaterborneError`) unless
  ``overwrite`` is given;
* an ``--out`` that is a file, a folder that cannot be written, a full disk: one clear
  :class:`~waterborne.errors.WaterborneError` naming the path, never a traceback;
* on an error or Ctrl-C the temporary folder is removed and the previous folder is
  untouched.

Each folder it writes holds a marker :data:`MARKER` (job, scenario, ``complete``), which is
how a later run recognises its own output.

>>> with OutputFolder("out/run", job="run", scenario="scenarios/ch7_itt.toml") as tmp:   # doctest: +SKIP
...     write_everything_into(tmp)
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

from waterborne import __version__, interrupt
from waterborne.errors import WaterborneError
from waterborne.io import write_json

#: the marker file every output folder of this project holds
MARKER = ".waterborne-output.json"


def _os_message(exc: OSError) -> str:
    reason = exc.strerror or str(exc)
    if exc.errno == errno.ENOSPC:
        reason = "no space left on the device"
    elif exc.errno in (errno.EACCES, errno.EPERM):
        reason = "permission denied"
    elif exc.errno == errno.EROFS:
        reason = "read-only file system"
    return reason


class OutputFolder:
    """Context manager: yields the temporary folder to write into; swaps it in on success.

    ``job`` names the command ("simulate", "run", "schedule", "sweep"), ``scenario`` the
    scenario file (or the embedded scenario's path); ``option`` is how the target is named
    in messages.
    """

    def __init__(self, target: str | os.PathLike, job: str, scenario: str | os.PathLike | None,
                 overwrite: bool = False, option: str = "--out"):
        self.shown = str(target)
        self.target = Path(os.path.abspath(target))
        self.job = job
        self.scenario = None if scenario is None else str(Path(scenario).resolve())
        self.overwrite = overwrite
        self.option = option
        self.tmp: Path | None = None
        self.previous = False  # the target held output before this job
        self._created: list[Path] = []  # parent folders this object made
        self._remove_cleanup = None

    # ---------------------------------------------------------------- checks
    def _where(self) -> str:
        return f"{self.option} {self.shown}"

    def check(self) -> None:
        """Refuse a target that is a file, not writable, or holds output of another kind."""
        t = self.target
        if t.exists() and not t.is_dir():
            raise WaterborneError(f"{self._where()}: is a file, expected a folder (or a path that does not exist yet)")
        protected = [Path.cwd(), Path.home()]
        if self.scenario is not None:
            protected.append(Path(self.scenario).parent)
        for p in protected:
            p = Path(os.path.abspath(p))
            if t == p or t in p.parents:
                raise WaterborneError(f"{self._where()}: refusing to replace {t}, which holds {p} "
                                      "(the current folder, the home folder or the scenario's folder); choose another --out")
        for parent in t.parents:
            if parent.exists():
                if not parent.is_dir():
                    raise WaterborneError(f"{self._where()}: {parent} is a file, expected a folder")
                if not os.access(parent, os.W_OK | os.X_OK) and not t.exists():
                    raise WaterborneError(f"{self._where()}: cannot create the folder in {parent} (permission denied)")
                break
        if not t.exists():
            return
        if not os.access(t, os.W_OK | os.X_OK):
            raise WaterborneError(f"{self._where()}: the folder is not writable (permission denied)")
        if not os.access(t.parent, os.W_OK | os.X_OK):
            raise WaterborneError(f"{self._where()}: cannot replace the folder: its parent "
                                  f"{t.parent} is not writable (permission denied)")
        entries = sorted(p.name for p in t.iterdir())
        if not entries:
            return
        self.previous = True
        if self.overwrite:
            return
        marker = self.read_marker(t)
        hint = "; give --overwrite to replace it, or choose another --out"
        if marker is None:
            shown = ", ".join(entries[:5]) + (", ..." if len(entries) > 5 else "")
            raise WaterborneError(f"{self._where()}: the folder holds files that are not a waterborne output "
                                  f"(no {MARKER} marker: {shown}){hint}")
        if marker.get("job") != self.job:
            raise WaterborneError(f"{self._where()}: the folder holds the output of "
                                  f"'waterborne {marker.get('job')}', not of 'waterborne {self.job}'{hint}")
        if marker.get("scenario") != self.scenario:
            raise WaterborneError(f"{self._where()}: the folder holds the output of scenario "
                                  f"{marker.get('scenario')}, not of {self.scenario}{hint}")

    @staticmethod
    def read_marker(folder: Path) -> dict | None:
        """The marker of a folder this project wrote, or None."""
        try:
            doc = json.loads((Path(folder) / MARKER).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return doc if isinstance(doc, dict) else None

    def _marker(self, complete: bool) -> dict:
        return {"job": self.job, "scenario": self.scenario, "complete": complete,
                "waterborne": __version__, "written": time.strftime("%Y-%m-%dT%H:%M:%S%z")}

    # ---------------------------------------------------------------- life cycle
    def __enter__(self) -> Path:
        self.check()
        parent = self.target.parent
        try:
            missing = [p for p in [parent, *parent.parents] if not p.exists()]
            for p in reversed(missing):
                p.mkdir()
                self._created.append(p)
            self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.tmp-", dir=parent))
            os.chmod(self.tmp, 0o777 & ~_umask())
            write_json(self.tmp / MARKER, self._marker(False))
        except OSError as exc:
            self._discard()
            raise WaterborneError(f"{self._where()}: cannot write there ({_os_message(exc)})") from None
        self._remove_cleanup = interrupt.on_hard_exit(self._discard)
        interrupt.set_note(f"no output written; previous output in {self.shown} kept" if self.previous
                           else "no output written")
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is not None and issubclass(exc_type, KeyboardInterrupt):
            interrupt.acknowledge()
        try:
            if exc_type is None:
                try:
                    self._commit()
                except OSError as err:
                    raise WaterborneError(f"{self._where()}: cannot write the output ({_os_message(err)})") from None
                interrupt.set_note(f"output in {self.shown} is complete")
                return False
            self._discard()
            if issubclass(exc_type, OSError):
                where = exc.filename or self.target  # an OSError names its file when it has one
                raise WaterborneError(f"{self._where()}: cannot write {where} ({_os_message(exc)})") from None
            return False
        finally:
            if self._remove_cleanup is not None:
                self._remove_cleanup()
                self._remove_cleanup = None

    def _commit(self) -> None:
        assert self.tmp is not None
        write_json(self.tmp / MARKER, self._marker(True))
        old = None
        if self.target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.old-", dir=self.target.parent))
            os.rmdir(old)
            os.rename(self.target, old)
        try:
            os.rename(self.tmp, self.target)
        except BaseException:
            if old is not None and not self.target.exists():
                os.rename(old, self.target)
            raise
        self.tmp = None
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def _discard(self) -> None:
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None
        for p in reversed(self._created):
            try:
                p.rmdir()
            except OSError:
                break
        self._created = []


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
