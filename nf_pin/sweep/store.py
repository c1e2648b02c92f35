"""The output folder of a sweep: one Parquet part per finished point, consolidated at the end.

Layout of ``out/``::

    sweep.json          the normalized spec and its hash (a different spec is refused)
    parts/<id>.parquet  one row per finished point, written atomically as it finishes
    models/*.npz        the identified T-S models (one per arm + identification settings)
    results.parquet     every point of the spec, one row each, in point order
    results.csv         the same with --csv (per-joint lists as JSON arrays)
    summary.png         the heat map of :mod:`nf_pin.sweep.figure`

Every file is written to a temporary name in the same folder and moved into place with
``os.replace``, so an interrupted sweep leaves only whole files, and a part on disk is a point
done. A point has one part file named by its id, so a point computed twice is still one row.
"""

from __future__ import annotations

import csv
import json
from datetime import UTC, datetime
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from nf_pin.atomic import lock_folder, unlock_folder, write_atomically
from nf_pin.exceptions import OutputError
from nf_pin.sweep.spec import PARAMETERS, SweepSpec

__all__ = ["ResultStore", "table_schema", "atomic_write", "utc_now", "STATUSES", "FORMAT_NAME"]

FORMAT_NAME = "nf-pin-sweep"
FORMAT_VERSION = 1
#: ``ok``: ran to the end; ``diverged``: the simulator stopped it; ``failed``: an error (see ``message``).
STATUSES = ("ok", "diverged", "failed")
_LIST = pa.list_(pa.float64())
#: Columns a part must have to be read back (the others may be missing from older parts).
_KEY_COLUMNS = ("point_id", "index", "controller", "status")
#: Columns after the parameters: (name, type).
_RESULT_COLUMNS = [
    ("status", pa.string()), ("message", pa.string()), ("tracking", pa.string()), ("tracking_reason", pa.string()),
    ("effort_ratio_max", pa.float64()), ("effort_ratio_after1_max", pa.float64()), ("saturated_fraction", pa.float64()),
    ("rms_last10_norm", pa.float64()), ("rms_first10_norm", pa.float64()),
    ("rms_last10", _LIST), ("max_last10", _LIST), ("rms_first10", _LIST), ("max_first10", _LIST),
    ("tau_rms", _LIST), ("tau_max", _LIST), ("weights_norm_end", pa.float64()), ("neurons", pa.int64()),
    ("steps", pa.int64()), ("sim_wall_s", pa.float64()), ("wall_s", pa.float64()), ("cpu_s", pa.float64()),
    ("worker", pa.string()), ("finished_at", pa.timestamp("ms", tz="UTC")),
    ("dt_run", pa.float64()), ("refinement", pa.string()),
]


def table_schema(spec: SweepSpec) -> pa.Schema:
    """Columns of the results table of ``spec``.

    ``point_id, index, controller, arm, scenario, duration, dt``, then one column per parameter
    of the spec (float64, int64 for ``identification_seed``, a list of floats when a value is
    given per joint; null for a controller that does not use it), then the results
    (``_RESULT_COLUMNS``).

    Parameters
    ----------
    spec : SweepSpec
        The sweep.

    Returns
    -------
    pyarrow.Schema
        The columns and their types.
    """
    vec = spec.vector_parameters()
    fields = [("point_id", pa.string()), ("index", pa.int64()), ("controller", pa.string()), ("arm", pa.string()),
              ("scenario", pa.string()), ("duration", pa.float64()), ("dt", pa.float64())]
    for name in PARAMETERS:
        if name in spec.parameters:
            typ = _LIST if name in vec else (pa.int64() if name == "identification_seed" else pa.float64())
            fields.append((name, typ))
    fields += _RESULT_COLUMNS
    return pa.schema(fields)


def atomic_write(path: Path, write) -> Path:
    """Call ``write(fh)`` on an open binary file that then replaces ``path`` (:func:`write_atomically`)."""
    return write_atomically(Path(path), write)


class ResultStore:
    """The output folder of one sweep spec (see the module docstring).

    Parameters
    ----------
    out : Path
        The output folder.
    spec : SweepSpec
        The sweep whose results it holds.
    """

    def __init__(self, out: Path, spec: SweepSpec) -> None:
        self.out = Path(out)
        self.spec = spec
        self.schema = table_schema(spec)
        self.parts = self.out / "parts"
        self.models = self.out / "models"

    @classmethod
    def open(cls, out, spec: SweepSpec, *, force: bool = False) -> ResultStore:
        """Create ``out`` or reopen it for the same spec.

        Parameters
        ----------
        out : str or Path
            The output folder.
        spec : SweepSpec
            The sweep.
        force : bool, default False
            Take over a folder made by a different spec; the parts of points that are also in this
            spec (same id, hence same settings) are reused.

        Returns
        -------
        ResultStore
            The store, its ``parts`` folder created.

        Raises
        ------
        OutputError
            ``out`` was made by a different spec (unless ``force``), is a file, is a folder that
            holds other files and no ``sweep.json`` (a sweep never writes among files it did not
            write), or cannot be written.
        """
        store = cls(Path(out), spec)
        meta_path = store.out / "sweep.json"
        if store.out.exists() and not store.out.is_dir():
            raise OutputError(f"--out {store.out} is a file, not a folder")
        if store.out.is_dir() and not meta_path.exists():
            others = sorted(p.name for p in store.out.iterdir() if p.name != store.lock_path.name)
            if others:  # a sweep writes only into a new or empty folder, or one it wrote (sweep.json)
                shown = ", ".join(others[:3]) + (", ..." if len(others) > 3 else "")
                raise OutputError(f"--out {store.out} is not empty and was not written by `nf-pin sweep` ({shown}): "
                                  "choose a new or empty folder")
        if meta_path.exists():
            try:
                meta = json.loads(meta_path.read_text())
                old = meta.get("spec_hash") if isinstance(meta, dict) and meta.get("format") == FORMAT_NAME else None
            except (OSError, ValueError):
                old = None
            if old is None and not force:
                raise OutputError(f"{meta_path} is not an nf-pin sweep file: use another --out folder or --force")
            if old != spec.spec_hash and not force:
                raise OutputError(f"{store.out} holds a sweep of a different spec (hash {old}, this spec "
                                  f"{spec.spec_hash}): use another --out folder, or --force to reuse it")
        try:
            store.parts.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot create {store.parts}: {exc.strerror or exc}") from None
        lock_folder(store.out, store.lock_path)  # one sweep at a time in a folder: a second is refused
        meta = {"format": FORMAT_NAME, "format_version": FORMAT_VERSION, "spec_hash": spec.spec_hash,
                "source": str(spec.source) if spec.source else None, "points": len(spec.points()),
                "spec": spec.to_dict()}
        atomic_write(meta_path, (json.dumps(meta, indent=2) + "\n").encode())
        return store

    # ------------------------------------------------------------------ parts
    @property
    def lock_path(self) -> Path:
        """The lock file inside ``out`` held while a sweep writes it (removed by :meth:`close`)."""
        return self.out / ".nf-pin-lock"

    def close(self) -> None:
        """Unlock the folder (the end of a run)."""
        unlock_folder(self.lock_path)

    def part_path(self, point_id: str) -> Path:
        """The file of a point's row.

        Parameters
        ----------
        point_id : str
            The point's id.

        Returns
        -------
        Path
            ``parts/<point_id>.parquet`` inside the folder.
        """
        return self.parts / f"{point_id}.parquet"

    def write_row(self, row: dict) -> Path:
        """Write one finished point as ``parts/<point_id>.parquet`` (atomically; replaces an older one).

        Parameters
        ----------
        row : dict
            The point's results, by column of :func:`table_schema` (``point_id`` included).

        Returns
        -------
        Path
            The file written.
        """
        table = pa.Table.from_pylist([self._conform(row)], schema=self.schema)
        return atomic_write(self.part_path(row["point_id"]), lambda fh: pq.write_table(table, fh))

    def _conform(self, row: dict) -> dict:
        out = {}
        for f in self.schema:
            v = row.get(f.name)
            if isinstance(v, tuple):
                v = list(v)
            if pa.types.is_list(f.type) and v is not None and not isinstance(v, list):
                v = [float(v)] * self.spec.n  # a scalar of a per-joint column: the same at every joint
            out[f.name] = v
        return out

    def read_part(self, point_id: str) -> pa.Table | None:
        """The row of a finished point, cast to this spec's schema, or None (missing, unreadable, other schema).

        Parameters
        ----------
        point_id : str
            The point's id.

        Returns
        -------
        pyarrow.Table or None
            The one-row table, or None.
        """
        path = self.part_path(point_id)
        if not path.exists():
            return None
        try:
            table = pq.read_table(path)
            for f in self.schema:  # a column added since the part was written: null
                if f.name not in table.column_names and f.nullable and f.name not in _KEY_COLUMNS:
                    table = table.append_column(f.name, pa.nulls(table.num_rows, f.type))
            table = table.select(self.schema.names).cast(self.schema)
        except (OSError, ValueError, KeyError, pa.ArrowException):
            return None
        if table.num_rows != 1 or table.column("point_id")[0].as_py() != point_id:
            return None
        return table

    def done(self, points) -> dict[str, str]:
        """point_id -> status of the points of ``points`` already done (``ok`` or ``diverged``).

        ``failed`` points are not done: a re-run computes them again; nor is a ``diverged`` point
        without ``dt_run`` (stored before a diverged run was integrated again at ``dt / refine``).

        Parameters
        ----------
        points : iterable of SweepPoint
            The points to look for.

        Returns
        -------
        dict of str -> str
            ``point_id`` to ``"ok"`` or ``"diverged"``, for the points done.
        """
        on_disk = {p.stem for p in self.parts.glob("*.parquet")}
        out = {}
        for p in points:
            if p.point_id in on_disk:
                t = self.read_part(p.point_id)
                if t is not None:
                    status = t.column("status")[0].as_py()
                    # a divergence stored without ``dt_run`` predates the second run at dt / refine
                    # (RunOptions.refine): computed again, the loop may track at the smaller step
                    stale = status == "diverged" and t.column("dt_run")[0].as_py() is None
                    if status in ("ok", "diverged") and not stale:
                        out[p.point_id] = status
        return out

    # ------------------------------------------------------------------ consolidation
    def consolidate(self, points, *, csv_too: bool = False) -> pa.Table:
        """Write ``results.parquet`` (and ``results.csv``): one row per point of ``points`` done, in point order.

        Rows are deduplicated by point id (one part per id, the latest write wins).

        Parameters
        ----------
        points : sequence of SweepPoint
            The sweep's points, in order.
        csv_too : bool, default False
            Write ``results.csv`` as well.

        Returns
        -------
        pyarrow.Table
            The results table written.
        """
        tables = {}
        for p in points:
            if p.point_id not in tables:
                t = self.read_part(p.point_id)
                if t is not None:
                    tables[p.point_id] = t
        table = pa.concat_tables(list(tables.values())) if tables else self.schema.empty_table()
        index = {p.point_id: p.index for p in points}  # a reused part (--force) may come from another order
        table = table.set_column(table.schema.get_field_index("index"), "index",
                                 pa.array([index[i] for i in table.column("point_id").to_pylist()], pa.int64()))
        atomic_write(self.out / "results.parquet", lambda fh: pq.write_table(table, fh))
        if csv_too:
            atomic_write(self.out / "results.csv", lambda fh: _write_csv(table, fh))
        return table


def _write_csv(table: pa.Table, fh) -> None:
    """CSV of the table into the binary file ``fh``; list columns as JSON arrays, ISO 8601 times."""
    import io

    names = table.column_names
    text = io.TextIOWrapper(fh, encoding="utf-8", newline="")
    w = csv.writer(text)
    w.writerow(names)
    for r in table.to_pylist():
        w.writerow([_csv_cell(r[k]) for k in names])
    text.flush()
    text.detach()


def _csv_cell(v):
    if v is None:
        return ""
    if isinstance(v, list):
        return json.dumps(v)
    if hasattr(v, "isoformat"):
        return v.isoformat()
    if isinstance(v, float):
        return repr(v)
    return v


def utc_now() -> datetime:
    """The current time, for the ``finished_at`` column."""
    return datetime.now(UTC)
