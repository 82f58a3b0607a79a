"""ISO/TS 15066 body-region limits, read from the package's data file (the one source of truth).

`body_regions()` maps region names (skull_forehead, face, neck, back_shoulders, chest, abdomen,
pelvis, upper_arm, lower_arm, hand, thigh, lower_leg) to :class:`BodyRegion` records.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from typing import Dict, Mapping

CONTACTS = ("quasi-static", "transient")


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

    def _check_contact(self, contact: str) -> None:
        if contact not in CONTACTS:
            raise ValueError(f"contact = {contact!r}: expected one of {', '.join(map(repr, CONTACTS))}")

    def force_limit(self, contact: str = "quasi-static") -> float:
        """[N] the force limit of the contact type."""
        self._check_contact(contact)
        return self.force * (self.transient_factor if contact == "transient" else 1.0)

    def c(self, contact: str = "quasi-static") -> float:
        """[sqrt(N*m)] c = F/sqrt(k), the kernel's per-point coefficient."""
        return self.force_limit(contact) / math.sqrt(self.k)

    def inv_mass(self, contact: str = "quasi-static") -> float:
        """[1/kg] 1/m_H for the kernel: 0 for a clamped (quasi-static) contact, 1/m_H for a free one."""
        self._check_contact(contact)
        return 0.0 if contact == "quasi-static" else 1.0 / self.mass


def _positive(where: str, value) -> float:
    if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{where} = {value!r}: expected a finite number > 0")
    return float(value)


def parse_table(table: Mapping, source: str = "table") -> Dict[str, BodyRegion]:
    """Body regions from a parsed table in the schema of data/iso_ts_15066.toml."""
    factor = _positive(f"{source}: transient_factor", table.get("transient_factor", 2.0))
    regions = table.get("regions")
    if not isinstance(regions, Mapping) or not regions:
        raise ValueError(f"{source}: missing [regions.<name>] tables")
    out = {}
    for name, rec in regions.items():
        where = f"{source}: regions.{name}"
        for key in ("force_n", "spring_constant_n_per_m", "effective_mass_kg"):
            if key not in rec:
                raise ValueError(f"{where}: missing field {key!r}")
        pressure = {k: _positive(f"{where}.pressure_pa.{k}", v) for k, v in rec.get("pressure_pa", {}).items()}
        out[name] = BodyRegion(
            name=name,
            label=str(rec.get("label", name)),
            force=_positive(f"{where}.force_n", rec["force_n"]),
            k=_positive(f"{where}.spring_constant_n_per_m", rec["spring_constant_n_per_m"]),
            mass=_positive(f"{where}.effective_mass_kg", rec["effective_mass_kg"]),
            pressure=pressure,
            transient_factor=factor,
        )
    return out


@lru_cache(maxsize=1)
def _standard_regions() -> Dict[str, BodyRegion]:
    text = resources.files("cobotsafe").joinpath("data/iso_ts_15066.toml").read_text()
    return parse_table(tomllib.loads(text), "iso_ts_15066.toml")


def body_regions() -> Dict[str, BodyRegion]:
    """The 12 ISO/TS 15066 Annex A body regions, by name."""
    return dict(_standard_regions())
