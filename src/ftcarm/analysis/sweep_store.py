"""A sweep's results folder: its manifest, the part files of one spec hash (each a chunk of
runs, written atomically), resuming where it stopped, and the consolidated table.

A folder that holds another spec hash's results is refused (``fresh=True`` discards them);
a folder that no sweep wrote is written into as long as none of its files has the name of
a sweep output (:mod:`ftcarm.outdir`).
"""

from __future__ import annotations

import json
import re
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ftcarm import outdir
from ftcarm.analysis.sweep_report import OUTPUTS
from ftcarm.analysis.sweep_runs import schema
from ftcarm.analysis.sweep_spec import FORMAT, SweepSpec, spec_identity
from ftcarm.errors import ConfigError
from ftcarm.sweep_folder import MANIFEST, RESULTS

PART_PREFIX = "part-"
PART_NAME = re.compile(r"part-(?P<hash>[0-9a-f]{16})-\d{6}-\d{6}\.parquet")
"""A part file's name: ``part-<spec hash>-<first run>-<last run>.parquet``."""
SPEC_FILES = ("sweep.toml", "scenario.toml", "arm.toml")  # the resolved spec, re-runnable
REPORT = "report.html"  # `ftcarm report` / `--report` (ftcarm.outputs.webreport), when asked for


class Store:
    """A results folder: manifest, part files of one spec hash, the consolidated table."""

    def __init__(self, spec: SweepSpec, out_dir: Path) -> None:
        self.spec = spec
        self.dir = Path(out_dir)
        self.hash = spec.hash

    # parts ----------------------------------------------------------------
    def part_name(self, runs: Sequence[int]) -> str:
        return f"{PART_PREFIX}{self.hash}-{min(runs):06d}-{max(runs):06d}.parquet"

    def parts(self) -> list[Path]:
        """The part files of this spec hash, by name."""
        return sorted(p for p in self.dir.glob(f"{PART_PREFIX}{self.hash}-*.parquet")
                      if PART_NAME.fullmatch(p.name))  # fmt: skip

    def other_parts(self) -> list[Path]:
        """Part files that a sweep of another spec hash wrote here (:func:`written_part`)."""
        ours = f"{PART_PREFIX}{self.hash}-"
        return [p for p in sorted(self.dir.glob(f"{PART_PREFIX}*.parquet"))
                if not p.name.startswith(ours) and written_part(p)]  # fmt: skip

    def write_part(self, table: Any, runs: Sequence[int]) -> Path:
        path = self.dir / self.part_name(runs)
        write_table(table, path)
        return path

    def done_runs(self) -> set[int]:
        """Runs with a row for every controller in the part files (unreadable parts ignored)."""
        import pyarrow.parquet as pq

        seen: dict[int, set[str]] = {}
        for path in self.parts():
            try:
                t = pq.read_table(path, columns=["run", "controller"])
            except Exception as exc:  # a damaged part counts as missing; it gets rewritten
                print(f"ftcarm sweep: ignoring unreadable {path.name}: {exc}", file=sys.stderr)
                continue
            for r, c in zip(t["run"].to_pylist(), t["controller"].to_pylist(), strict=True):
                seen.setdefault(r, set()).add(c)
        want = set(self.spec.controllers)
        return {r for r, cs in seen.items() if want <= cs}

    def read(self, runs: int) -> Any:
        """Every row of runs ``0..runs-1`` from the parts: sorted, one per (run, controller)."""
        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.parquet as pq

        sch = schema(self.spec)
        tables = []
        for path in self.parts():
            try:
                tables.append(pq.read_table(path, schema=sch))
            except Exception:  # reported by done_runs
                continue
        if not tables:
            return sch.empty_table()
        t = pa.concat_tables(tables)
        t = t.filter(pc.less(t["run"], runs))
        ctrl = pc.index_in(t["controller"], value_set=pa.array(self.spec.controllers))
        key = t["run"].to_numpy() * len(self.spec.controllers) + ctrl.to_numpy()
        _, first = np.unique(key, return_index=True)  # sorted keys, first occurrence
        return t.take(pa.array(first)).replace_schema_metadata(sch.metadata)

    # manifest -------------------------------------------------------------
    def open(self, fresh: bool) -> None:
        """Create the folder; refuse (or with ``fresh`` clear) results of another spec hash.

        A folder that no sweep wrote (no sweep manifest) is written into as long as none of
        its files has the name of a sweep output (:mod:`ftcarm.outdir`); its files stay.
        """
        outdir.prepare(self.dir, "sweep", self.outputs(), self.owned())
        path = self.dir / MANIFEST
        old = None
        if path.exists():
            try:
                old = json.loads(path.read_text(encoding="utf-8")).get("spec_hash")
            except (OSError, ValueError, AttributeError):
                old = "<unreadable>"
        stale = (old is not None and old != self.hash) or bool(self.other_parts())
        if stale and not fresh:
            raise ConfigError(self.spec.source, "", self._stale_message(old))
        if fresh:
            self.clear()
        self._clean_temporaries()
        if old != self.hash or fresh:
            manifest = {
                "sweep": self.spec.name, "spec_hash": self.hash, "source": self.spec.source,
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "identity": spec_identity(self.spec),
            }  # fmt: skip
            outdir.write_atomically(path, json.dumps(manifest, indent=2) + "\n")

    def _stale_message(self, old: str | None) -> str:
        """Why this folder's results are not this spec's: another spec, or an older ftcarm
        whose files mean something else (:data:`FORMAT`)."""
        fix = "pass --fresh (fresh=True) to discard them, or choose another --out"
        manifest = outdir.read_manifest(self.dir) or {}
        identity = manifest.get("identity")
        found = identity.get("format") if isinstance(identity, dict) else None
        if isinstance(found, int) and found != FORMAT:
            return (f"{self.dir} holds sweep results of an older ftcarm (results format "
                    f"{found}; this one writes format {FORMAT}, with other column names, "
                    f"docs/sweeps.md); {fix}")  # fmt: skip
        return (f"{self.dir} holds results of a different spec (hash {old or 'in part names'}, "
                f"this spec {self.hash}); {fix}")  # fmt: skip

    def outputs(self) -> list[str]:
        """Names a sweep writes here (this spec's part files found here, since theirs vary)."""
        parts = [p.name for p in self.parts()] if self.dir.is_dir() else []
        return [RESULTS, *OUTPUTS, REPORT, *SPEC_FILES, *parts]

    def owned(self) -> list[str]:
        """Everything :meth:`outputs` names, if a sweep's manifest marks the folder as ours."""
        ours = self.dir.is_dir() and outdir.manifest_kind(outdir.read_manifest(self.dir)) == "sweep"
        return self.outputs() if ours else []

    def clear(self) -> None:
        """Remove what sweeps wrote here: the part files of any spec hash that a sweep wrote
        (:func:`written_part`: a file that merely has such a name stays), results, summary,
        figures, report, resolved spec, manifest (:meth:`open` has checked that the folder
        is a sweep's, or that none of these names is someone else's)."""
        for p in sorted(self.dir.glob(f"{PART_PREFIX}*.parquet")):
            if written_part(p):
                p.unlink()
        for name in (MANIFEST, RESULTS, *OUTPUTS, REPORT, *SPEC_FILES):
            (self.dir / name).unlink(missing_ok=True)

    def _clean_temporaries(self) -> None:
        """Remove temporary files of this folder's outputs (:func:`ftcarm.outdir.temporary_path`,
        and summary.md's and the figures' in :mod:`ftcarm.analysis.sweep_report`) left by a killed
        process (whose pid is no longer alive); nothing else."""
        names = {MANIFEST, RESULTS, *OUTPUTS, REPORT, *SPEC_FILES}
        for p in self.dir.glob(f".*{outdir.TEMPORARY_MARK}*"):
            m = outdir.TEMPORARY_NAME.fullmatch(p.name)
            if m is None or not (m["name"] in names or PART_NAME.fullmatch(m["name"])):
                continue
            if not outdir.alive(int(m["pid"])):
                p.unlink(missing_ok=True)


def written_part(path: Path) -> bool:
    """Whether ``path`` is a part file that a sweep wrote: its name is :data:`PART_NAME`'s
    and its Parquet schema records the same spec hash (``ftcarm.spec_hash``, which
    :func:`schema` writes). A file that only looks like one, or that cannot be read, is not."""
    import pyarrow.parquet as pq

    m = PART_NAME.fullmatch(path.name)
    if m is None:
        return False
    try:
        meta = pq.read_schema(path).metadata or {}
    except Exception:  # not Parquet, unreadable: not one we can tell is ours
        return False
    return meta.get(b"ftcarm.spec_hash") == m["hash"].encode()


def write_table(table: Any, path: Path) -> None:
    """``table`` as Parquet at ``path``, atomically (:func:`ftcarm.outdir.replace_atomically`)."""
    import pyarrow.parquet as pq

    outdir.replace_atomically(path, lambda tmp: pq.write_table(table, tmp))
