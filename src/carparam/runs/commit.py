"""One commit of a run's outputs: the whole set becomes visible at once, or not at all.

A run's published files (``parameters.xlsx``, ``parameters.json``, ``aero_nn.json``,
``report.html``: :data:`OUTPUT_NAMES`) are written into a fresh run folder, which one atomic
``rename`` of a symlink then makes current::

    out/<car>/
        runs/<run id>/parameters.xlsx ...   # one complete folder per committed run (last `keep` kept)
        current -> runs/<run id>            # the one atomic switch
        parameters.xlsx -> current/parameters.xlsx   # the stable names, fixed symlinks
        parameters.json -> current/parameters.json
        ...

Steps of :meth:`OutputCommit.commit` (a kill at any instant leaves the previous or the new set,
each complete, never a mix):

1. the files are written into ``runs/<run id>.partial/`` and fsynced; a kill here leaves only a
   ``.partial`` folder, which the next commit removes (:func:`clean_stale`);
2. the folder is renamed ``runs/<run id>`` (atomic; still not visible);
3. the stable names are made symlinks through ``current`` (once; an older layout's regular
   files are first moved into a run folder of their own, so the previous set stays visible);
4. ``current`` is replaced by a symlink to the new run folder: ``os.replace``, atomic on POSIX;
5. run folders beyond the last ``keep`` are removed.

A name the new set lacks (a car without an aero stage has no ``aero_nn.json``) then resolves to
nothing: it is not part of that set. One writer per output folder at a time (the flow of one
car); readers need nothing but the stable names. POSIX symlinks are required.
"""

from __future__ import annotations

import os
import re
import shutil
import time
import uuid
from functools import partial
from pathlib import Path
from typing import Literal

__all__ = [
    "OUTPUT_NAMES",
    "OutputCommit",
    "commit_outputs",
    "check_writable",
    "clean_stale",
    "current_run",
    "publish_run",
    "read_output_set",
]

#: The files of one run that must be visible together.
OUTPUT_NAMES: tuple[str, ...] = ("parameters.xlsx", "parameters.json", "aero_nn.json", "report.html")

RUNS = "runs"
CURRENT = "current"
_RUN_ID = re.compile(r"^([0-9]{8}T[0-9]{6}\.[0-9]{9}|legacy)-[0-9a-f]{8}$")


def _checkpoint(step: str) -> None:
    """Hook between the steps of a commit (the crash test kills the writer here); no-op otherwise."""


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _new_run_id() -> str:
    """``<UTC time to the ns>-<random>``: names sort in creation order."""
    ns = time.time_ns()
    return (
        time.strftime("%Y%m%dT%H%M%S", time.gmtime(ns // 1_000_000_000))
        + f".{ns % 1_000_000_000:09d}-"
        + uuid.uuid4().hex[:8]
    )


def clean_stale(out_dir: str | os.PathLike) -> list[Path]:
    """Remove what a killed writer left: ``runs/*.partial`` folders, ``.*.partial`` files, temp links.

    Returns
    -------
    list of pathlib.Path
        What was removed.
    """
    out = Path(out_dir)
    removed: list[Path] = []
    runs = out / RUNS
    if runs.is_dir():
        for p in runs.iterdir():
            if p.name.endswith(".partial"):
                shutil.rmtree(p, ignore_errors=True) if p.is_dir() and not p.is_symlink() else p.unlink()
                removed.append(p)
    if out.is_dir():
        for p in out.iterdir():
            if p.name.startswith(".") and (p.name.endswith(".partial") or p.name.endswith(".link-tmp")):
                if p.is_dir() and not p.is_symlink():
                    shutil.rmtree(p, ignore_errors=True)
                else:
                    p.unlink()
                removed.append(p)
    return removed


def current_run(out_dir: str | os.PathLike) -> Path | None:
    """The committed run folder the stable names point at (None before the first commit)."""
    link = Path(out_dir) / CURRENT
    if not link.is_symlink():
        return None
    return (link.parent / os.readlink(link)).resolve()


def read_output_set(out_dir: str | os.PathLike, names=OUTPUT_NAMES) -> dict[str, bytes]:
    """Content of each stable name that exists, read through one resolution of ``current``.

    Resolving ``current`` once makes the set read consistent even while a commit swaps it.
    """
    out = Path(out_dir)
    run = current_run(out)
    base = run if run is not None else out
    result = {}
    for name in names:
        p = base / name
        if p.is_file():
            result[name] = p.read_bytes()
    return result


def _swap_symlink(link: Path, target: str) -> None:
    """Point ``link`` at ``target`` atomically (temp symlink + ``os.replace``)."""
    tmp = link.parent / f".{link.name}.{uuid.uuid4().hex[:8]}.link-tmp"
    os.symlink(target, tmp)
    os.replace(tmp, link)


class OutputCommit:
    """A run folder being filled; :meth:`commit` makes it the visible output set.

    Parameters
    ----------
    out_dir : str or os.PathLike
        ``out/<car>``.
    names : sequence of str, optional
        The stable names of the set (default :data:`OUTPUT_NAMES`).
    keep : int, optional
        Committed run folders kept (the current one included), >= 1.

    Examples
    --------
    >>> with OutputCommit(out_dir) as staged:             # doctest: +SKIP
    ...     write_outputs(staged.folder, ...)             # parameters.xlsx / .json into the run folder
    ...     (staged.folder / "aero_nn.json").write_bytes(network_bytes)
    ...     (staged.folder / "report.html").write_text(html)
    # leaving the block without an exception commits; with one, the staged folder is removed
    """

    def __init__(self, out_dir: str | os.PathLike, names=OUTPUT_NAMES, *, keep: int = 3):
        if keep < 1:
            raise ValueError(f"keep = {keep}; expected >= 1")
        self.out_dir = Path(out_dir)
        self.names = tuple(names)
        self.keep = keep
        self.run_id = _new_run_id()
        self.folder = self.out_dir / RUNS / f"{self.run_id}.partial"
        self.committed: Path | None = None

    def __enter__(self) -> OutputCommit:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        clean_stale(self.out_dir)
        self.folder.mkdir(parents=True)
        return self

    def __exit__(self, exc_type, exc, tb) -> Literal[False]:
        if exc_type is None:
            try:
                self.commit()
            except BaseException:
                shutil.rmtree(self.folder, ignore_errors=True)
                raise
        else:
            shutil.rmtree(self.folder, ignore_errors=True)
        return False

    def commit(self) -> Path:
        """Make the staged folder the visible set (steps 1-5 of the module docstring)."""
        unknown = sorted(p.name for p in self.folder.iterdir() if p.name not in self.names)
        if unknown:
            raise ValueError(f"staged files {unknown} are not output names {list(self.names)}")
        for p in self.folder.iterdir():
            with open(p, "rb") as f:
                os.fsync(f.fileno())
        _fsync_dir(self.folder)
        _checkpoint("staged")
        final = self.out_dir / RUNS / self.run_id
        os.replace(self.folder, final)
        _fsync_dir(final.parent)
        _checkpoint("renamed")
        self._stable_names()
        _checkpoint("linked")
        _swap_symlink(self.out_dir / CURRENT, f"{RUNS}/{self.run_id}")
        _fsync_dir(self.out_dir)
        _checkpoint("swapped")
        self._prune()
        _checkpoint("pruned")
        self.committed = final
        return final

    def _stable_names(self) -> None:
        """Make each stable name a symlink ``current/<name>``; keep an older layout's files visible."""
        out = self.out_dir
        wanted = {name: f"{CURRENT}/{name}" for name in self.names}
        if (
            all((out / n).is_symlink() and os.readlink(out / n) == t for n, t in wanted.items())
            and (out / CURRENT).is_symlink()
        ):
            return
        if not (out / CURRENT).is_symlink():
            # first commit here: the previous set (regular files of the older layout, if any) gets a run
            # folder of its own and becomes current, so swapping names to links changes nothing visible
            legacy_id = "legacy-" + uuid.uuid4().hex[:8]  # sorts as the oldest run
            staging = out / RUNS / f"{legacy_id}.partial"
            staging.mkdir(parents=True)
            for name in self.names:
                p = out / name
                if p.is_file() and not p.is_symlink():
                    shutil.copy2(p, staging / name)
            _fsync_dir(staging)
            os.replace(staging, out / RUNS / legacy_id)
            _checkpoint("legacy-staged")
            _swap_symlink(out / CURRENT, f"{RUNS}/{legacy_id}")
            _checkpoint("legacy-current")
        for name, target in wanted.items():
            link = out / name
            if link.is_symlink() and os.readlink(link) == target:
                continue
            _swap_symlink(link, target)
            _checkpoint(f"link:{name}")
        _fsync_dir(out)

    def _prune(self) -> None:
        for p in prunable_run_folders(self.out_dir, self.keep):
            shutil.rmtree(p, ignore_errors=True)


def prunable_run_folders(out_dir: str | os.PathLike, keep: int) -> list[Path]:
    """The committed run folders ``runs/<id>`` beyond the newest ``keep`` (never the current one), oldest first."""
    runs = Path(out_dir) / RUNS
    if not runs.is_dir():
        return []
    current = current_run(Path(out_dir))
    done = sorted(
        (p for p in runs.iterdir() if p.is_dir() and _RUN_ID.match(p.name)),
        key=lambda p: (not p.name.startswith("legacy-"), p.name),
    )
    old = done[: max(0, len(done) - keep)]
    return [p for p in old if current is None or p.resolve() != current]


def commit_outputs(out_dir: str | os.PathLike, files: dict, *, names=OUTPUT_NAMES, keep: int = 3) -> Path:
    """Write ``files`` (name -> bytes, str or a path to copy) as one committed output set.

    Parameters
    ----------
    out_dir : str or os.PathLike
        ``out/<car>``.
    files : dict
        Output name (one of ``names``) -> content: ``bytes``, ``str`` (UTF-8) or a path to copy.
    names, keep
        See :class:`OutputCommit`.

    Returns
    -------
    pathlib.Path
        The committed run folder.
    """
    with OutputCommit(out_dir, names, keep=keep) as staged:
        for name, content in files.items():
            dst = staged.folder / name
            if isinstance(content, bytes):
                dst.write_bytes(content)
            elif isinstance(content, str):
                dst.write_text(content, encoding="utf-8")
            else:
                shutil.copyfile(content, dst)
            _checkpoint(f"wrote:{name}")
    assert staged.committed is not None  # a clean exit committed the folder
    return staged.committed


def publish_run(
    out_dir: str | os.PathLike,
    *,
    car: str,
    inputs: dict,
    code_version: str,
    stages: dict,
    curves: dict | None = None,
    extra: dict | None = None,
    column_stages: tuple = (),
    network: str | os.PathLike | None = None,
    previous: dict | None = None,
    run_name: str | None = None,
    run_info: dict | None = None,
    keep: int = 3,
) -> dict:
    """Write a run's workbook, JSON, aero network and report as ONE committed set (the flow's publisher).

    The files go into a fresh run folder (:class:`OutputCommit`), which then becomes ``current`` in one
    rename; afterwards the run's document is archived under ``history/`` for ``carparam diff``.

    Parameters
    ----------
    out_dir : path
        ``out/<car>``.
    car, inputs, code_version, stages, curves, extra, column_stages
        See :func:`carparam.io.workbook.write_outputs`.
    network : path, optional
        The aero network file to publish as ``aero_nn.json`` (the aero stage's artefact).
    previous : dict, optional
        The previous run's document (:func:`carparam.runs.diff.read_previous_run`, read before this call).
    run_name, run_info
        See :func:`carparam.runs.report.finish_run`.
    keep : int
        Committed run folders kept.

    Returns
    -------
    dict
        ``xlsx``, ``json``, ``report`` (the stable names under ``out_dir``), ``run_folder``, ``doc``
        (the document written), ``changes_markdown``, ``archive`` (or None).
    """
    import json

    from carparam.io.workbook import write_outputs
    from carparam.runs.diff import archive_run, changes_markdown
    from carparam.runs.report import DEFAULTS as REPORT_DEFAULTS
    from carparam.runs.report import build_report_html

    out = Path(out_dir)
    report_name = REPORT_DEFAULTS["filename"]
    book = partial(write_outputs, car=car, inputs=inputs, code_version=code_version, stages=stages, curves=curves)
    with OutputCommit(out, keep=keep) as staged:
        _, js = book(staged.folder, extra=extra, column_stages=column_stages)
        _checkpoint("wrote:parameters")
        doc = json.loads(js.read_text())
        if network is not None:
            shutil.copyfile(network, staged.folder / "aero_nn.json")
            _checkpoint("wrote:aero_nn.json")
        # figures and links of the report are relative to out/<car>, where its stable name lies
        html = build_report_html(doc, out_dir=out, previous=previous, run_info=run_info)
        (staged.folder / report_name).write_text(html, encoding="utf-8")
        _checkpoint(f"wrote:{report_name}")
    assert staged.committed is not None
    md = changes_markdown(previous, doc, out_dir=out)
    archived = archive_run(out, doc, run_name) if run_name else None
    _checkpoint("archived")
    return {
        "xlsx": out / "parameters.xlsx",
        "json": out / "parameters.json",
        "report": out / report_name,
        "run_folder": staged.committed,
        "doc": doc,
        "changes_markdown": md,
        "archive": archived,
    }


def check_writable(folder: str | os.PathLike) -> Path:
    """Refuse an output folder that cannot be written, before any work is done.

    An existing folder must take a new file (tried: a read-only mount or a full disk shows here, where
    permission bits alone would not); a missing one needs its nearest existing parent to be a
    writable folder (nothing is created).

    Raises
    ------
    InputFileError
        Not a folder, or not writable; the message names the folder and why.
    """
    import tempfile

    from carparam.errors import InputFileError

    p = Path(folder).absolute()
    probe = p
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise InputFileError(f"output folder: {probe} is not a folder; expected a folder to write the results to", p)
    if probe == p:
        try:
            with tempfile.NamedTemporaryFile(dir=p, prefix=".carparam-write-test-", delete=True):
                pass
        except OSError as exc:
            raise InputFileError(
                f"output folder not writable ({exc.strerror or exc}); expected a folder you can write to", p
            ) from None
    elif not os.access(probe, os.W_OK | os.X_OK):
        raise InputFileError(
            f"output folder cannot be created: {probe} is not writable; expected a folder you can write to", p
        )
    return p
