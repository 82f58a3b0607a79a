"""ISO/TS 15066 body-region limits, read from the package's data file (the one source of truth).

`body_regions()` maps region names (skull_forehead, face, neck, back_shoulders, chest, abdomen,
pelvis, upper_arm, lower_arm, hand, thigh, lower_leg) to :class:`BodyRegion` records.
`load_table(path)` reads a user table (TOML or CSV) in the same schema, e.g. ISO 10218-2:2025 values
or a lab's own limits; the contact model that turns a table into the kernel's per-point c and
1/m_H is :class:`cobotsafe.contact.ContactModel`. The schema is described in docs/human.md §2.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Dict, Iterable, Mapping, Optional, Tuple, Union

from .checks import real

CONTACTS = ("quasi-static", "transient")

# Fields of one region record [unit]; the CSV columns carry the same names.
REQUIRED_FIELDS = ("force_n", "spring_constant_n_per_m", "effective_mass_kg")
OPTIONAL_FIELDS = ("label", "pressure_pa", "transient_factor", "transient")
_TOP_KEYS = ("standard", "transient_factor", "regions", "notes")
_PRESSURE_COLUMN = "pressure_pa."  # CSV: one column per sub-area, e.g. pressure_pa.temple [Pa]


@dataclass(frozen=True)
class BodyRegion:
    """Limits of one body region. SI units."""

    name: str
    label: str
    force: float               # [N] maximum quasi-static contact force F_max
    k: float                   # [N/m] effective spring constant
    mass: float                # [kg] effective mass m_H
    pressure: Mapping[str, float] = field(default_factory=dict)  # [Pa] quasi-static limit per sub-area
    transient_factor: float = 2.0  # [-] transient limits are this multiple of the quasi-static ones
    transient_allowed: bool = True  # [-] False: the standard gives no transient limits (head); see effective_contact

    def _check_contact(self, contact: str) -> None:
        if contact not in CONTACTS:
            raise ValueError(f"contact = {contact!r}: expected one of {', '.join(map(repr, CONTACTS))}")

    def effective_contact(self, contact: str = "quasi-static") -> str:
        """The contact type the limits are taken for: "transient" falls back to "quasi-static" for a
        region whose transient limits the standard does not give (skull/forehead, face), so that asking
        for a transient contact never relaxes their limits."""
        self._check_contact(contact)
        return contact if self.transient_allowed else "quasi-static"

    def force_limit(self, contact: str = "quasi-static") -> float:
        """[N] the force limit of the contact type."""
        contact = self.effective_contact(contact)
        return self.force * (self.transient_factor if contact == "transient" else 1.0)

    def pressure_limit(self, contact: str = "quasi-static", site: Optional[str] = None) -> float:
        """[Pa] the pressure limit of the contact type at sub-area `site` (None: the lowest of the region)."""
        contact = self.effective_contact(contact)
        if not self.pressure:
            raise ValueError(f"region {self.name!r} lists no pressure limit: a contact area cannot be used for it")
        if site is None:
            p = min(self.pressure.values())
        elif site in self.pressure:
            p = self.pressure[site]
        else:
            raise ValueError(f"region {self.name!r} has no pressure sub-area {site!r}: expected one of "
                             f"{', '.join(map(repr, self.pressure))}")
        return p * (self.transient_factor if contact == "transient" else 1.0)

    def c(self, contact: str = "quasi-static") -> float:
        """[sqrt(N*m)] c = F/sqrt(k), the kernel's per-point coefficient."""
        return self.force_limit(contact) / math.sqrt(self.k)

    def inv_mass(self, contact: str = "quasi-static") -> float:
        """[1/kg] 1/m_H for the kernel: 0 for a clamped (quasi-static) contact, 1/m_H for a free one."""
        contact = self.effective_contact(contact)
        return 0.0 if contact == "quasi-static" else 1.0 / self.mass


def _positive(where: str, value) -> float:
    number = real(where, value, "a finite number > 0")
    if not (math.isfinite(number) and number > 0):
        raise ValueError(f"{where} = {value!r}: expected a finite number > 0")
    return number


def _toml_lines(text: str) -> Dict[Tuple[str, str], int]:
    """{(region, key): line number} of `key = ...` lines inside `[regions.<region>]` tables (for messages)."""
    out: Dict[Tuple[str, str], int] = {}
    region = None
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        header = re.match(r"\[\s*regions\.([A-Za-z0-9_\-]+)\s*\]", stripped)
        if header:
            region = header.group(1)
            out[(region, "")] = number
        elif stripped.startswith("["):
            region = None
        elif region is not None:
            key = re.match(r"([A-Za-z0-9_\-]+)\s*=", stripped)
            if key:
                out.setdefault((region, key.group(1)), number)
    return out


def parse_table(table: Mapping, source: str = "table", *, known: Optional[Iterable[str]] = None,
                complete: bool = False, lines: Optional[Mapping[Tuple[str, str], int]] = None) -> Dict[str, BodyRegion]:
    """Body regions from a parsed table in the schema of data/iso_ts_15066.toml.

    known: the region names allowed (None: any); complete: every known name must be present;
    lines: {(region, key): line} of the source file, to name lines in messages. Unknown keys,
    missing fields and values that are not finite numbers > 0 raise ValueError naming the source,
    the line where known, the field and the value.
    """
    lines = lines or {}

    def where(name: str, key: str) -> str:
        line = lines.get((name, key), lines.get((name, "")))
        return f"{source}{f' line {line}' if line else ''}: regions.{name}" + (f".{key}" if key else "")

    if not isinstance(table, Mapping):
        raise ValueError(f"{source}: expected a table with [regions.<name>] entries, got {type(table).__name__}")
    unknown = sorted(set(table) - set(_TOP_KEYS))
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {', '.join(unknown)}: expected only {', '.join(_TOP_KEYS)}")
    factor = _positive(f"{source}: transient_factor", table.get("transient_factor", 2.0))
    regions = table.get("regions")
    if not isinstance(regions, Mapping) or not regions:
        raise ValueError(f"{source}: missing [regions.<name>] tables")
    known = None if known is None else tuple(known)
    if known is not None:
        bad = [n for n in regions if n not in known]
        if bad:
            raise ValueError(f"{where(bad[0], '')}: unknown region name {bad[0]!r}: expected one of {', '.join(known)}")
        if complete:
            missing = [n for n in known if n not in regions]
            if missing:
                raise ValueError(f"{source}: region(s) {', '.join(missing)} missing: a complete table lists all of "
                                 f"{', '.join(known)} (or load it with complete=False)")
    out = {}
    for name, rec in regions.items():
        if not isinstance(rec, Mapping):
            raise ValueError(f"{where(name, '')} is a {type(rec).__name__}: expected a table of fields")
        extra = sorted(set(rec) - set(REQUIRED_FIELDS) - set(OPTIONAL_FIELDS))
        if extra:
            raise ValueError(f"{where(name, extra[0])}: unknown field(s) {', '.join(extra)}: expected "
                             f"{', '.join(REQUIRED_FIELDS + OPTIONAL_FIELDS)}")
        for key in REQUIRED_FIELDS:
            if key not in rec:
                raise ValueError(f"{where(name, '')}: missing field {key!r}")
        raw_pressure = rec.get("pressure_pa", {})
        if not isinstance(raw_pressure, Mapping):
            raise ValueError(f"{where(name, 'pressure_pa')} = {raw_pressure!r}: expected a table of sub-area = Pa")
        pressure = {k: _positive(f"{where(name, 'pressure_pa')}.{k}", v) for k, v in raw_pressure.items()}
        label = rec.get("label", name)
        if not isinstance(label, str):
            raise ValueError(f"{where(name, 'label')} = {label!r}: expected a string")
        transient = rec.get("transient", True)
        if not isinstance(transient, bool):
            raise ValueError(f"{where(name, 'transient')} = {transient!r}: expected true or false")
        out[name] = BodyRegion(
            name=name,
            label=label,
            force=_positive(where(name, "force_n"), rec["force_n"]),
            k=_positive(where(name, "spring_constant_n_per_m"), rec["spring_constant_n_per_m"]),
            mass=_positive(where(name, "effective_mass_kg"), rec["effective_mass_kg"]),
            pressure=pressure,
            transient_factor=_positive(where(name, "transient_factor"), rec.get("transient_factor", factor)),
            transient_allowed=transient,
        )
    return out


@lru_cache(maxsize=1)
def _standard_regions() -> Dict[str, BodyRegion]:
    text = resources.files("cobotsafe").joinpath("data/iso_ts_15066.toml").read_text()
    return parse_table(tomllib.loads(text), "iso_ts_15066.toml", lines=_toml_lines(text))


def body_regions() -> Dict[str, BodyRegion]:
    """The 12 ISO/TS 15066 Annex A body regions, by name."""
    return dict(_standard_regions())


def region_names() -> Tuple[str, ...]:
    """The 12 standard region names in the order of the data file (label code i = the i-th name)."""
    return tuple(_standard_regions())


def _csv_table(text: str, source: str) -> Tuple[Dict, Dict[Tuple[str, str], int]]:
    """A CSV table (header row: name, the fields, pressure_pa.<site> columns) as the TOML mapping."""
    rows = list(csv.reader(io.StringIO(text)))
    numbered = [(i, r) for i, r in enumerate(rows, start=1) if r and not r[0].lstrip().startswith("#")
                and any(cell.strip() for cell in r)]
    if not numbered:
        raise ValueError(f"{source}: no header row: expected columns name, {', '.join(REQUIRED_FIELDS)}")
    header_line, header = numbered[0]
    header = [h.strip() for h in header]
    if "name" not in header:
        raise ValueError(f"{source} line {header_line}: no 'name' column: expected name, {', '.join(REQUIRED_FIELDS)}")
    for col in header:
        if col not in ("name", "label", "transient_factor", "transient") + REQUIRED_FIELDS and not (
                col.startswith(_PRESSURE_COLUMN) and len(col) > len(_PRESSURE_COLUMN)):
            raise ValueError(f"{source} line {header_line}: unknown column {col!r}: expected name, label, "
                             f"{', '.join(REQUIRED_FIELDS)}, transient_factor, transient, {_PRESSURE_COLUMN}<sub-area>")
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise ValueError(f"{source} line {header_line}: column {dup!r} appears twice")
    regions: Dict[str, Dict] = {}
    lines: Dict[Tuple[str, str], int] = {}
    for number, row in numbered[1:]:
        if len(row) != len(header):
            raise ValueError(f"{source} line {number}: {len(row)} cells, expected {len(header)} (one per column "
                             f"of the header on line {header_line})")
        cells = dict(zip(header, (c.strip() for c in row)))
        name = cells["name"]
        if not name:
            raise ValueError(f"{source} line {number}: empty region name")
        if name in regions:
            raise ValueError(f"{source} line {number}: region {name!r} appears twice (first on line "
                             f"{lines[(name, '')]})")
        rec: Dict = {}
        pressure: Dict[str, float] = {}
        for col, cell in cells.items():
            if col == "name" or cell == "":
                continue  # an empty cell is a field the region does not have (a missing required one is named below)
            if col == "label":
                rec["label"] = cell
                continue
            if col == "transient":
                if cell.lower() not in ("true", "false"):
                    raise ValueError(f"{source} line {number}: regions.{name}.transient = {cell!r}: expected true or false")
                rec["transient"] = cell.lower() == "true"
                continue
            try:
                value = float(cell)
            except ValueError:
                raise ValueError(f"{source} line {number}: regions.{name}.{col} = {cell!r}: expected a number") from None
            if col.startswith(_PRESSURE_COLUMN):
                pressure[col[len(_PRESSURE_COLUMN):]] = value
            else:
                rec[col] = value
        if pressure:
            rec["pressure_pa"] = pressure
        regions[name] = rec
        lines[(name, "")] = number
    return {"regions": regions}, lines


def load_table(path: Union[str, os.PathLike], *, complete: bool = True) -> Dict[str, BodyRegion]:
    """A body-region table from a TOML or CSV file (by extension) in the schema of the bundled one.

    Region names must be standard ones (region_names()); complete=True (default) requires all 12, so
    that no body region is left without a limit. SI units: force_n [N], pressure_pa [Pa],
    spring_constant_n_per_m [N/m], effective_mass_kg [kg], transient_factor [-], transient (true/false).
    Raises ValueError naming the file, the line where known, the field and the value.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"body-region table {path} does not exist")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"body-region table {path} could not be read as UTF-8 text: {exc}") from None
    suffix = path.suffix.lower()
    if suffix == ".toml":
        try:
            table = tomllib.loads(text)
        except ValueError as exc:   # TOMLDecodeError, an integer of more than 4300 digits
            raise ValueError(f"{path}: not valid TOML: {exc}") from None
        lines = _toml_lines(text)
    elif suffix == ".csv":
        table, lines = _csv_table(text, str(path))
    else:
        raise ValueError(f"body-region table {path}: unknown extension {path.suffix!r}: expected .toml or .csv")
    return parse_table(table, str(path), known=region_names(), complete=complete, lines=lines)
