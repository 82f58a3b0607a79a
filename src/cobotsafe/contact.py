"""The contact model: body-region limits -> the kernel's per-point c and 1/m_H (docs/human.md §3).

For region r under contact type t ("quasi-static" or "transient"):

    F_eff = scale * min(F_max(t), p_max(t) * A)     [N]   (the pressure term only when an area A is given)
    c     = F_eff / sqrt(k)                         [sqrt(N*m)]
    1/m_H = 0 (quasi-static: clamped) or 1/m_H (transient: free)   [1/kg]

F_max(t), p_max(t) are the table's quasi-static limits, times the transient factor for a transient
contact (a region without transient limits in the standard, the head, keeps its quasi-static ones;
BodyRegion.effective_contact). p_max is the lowest sub-area pressure of the region unless a sub-area
is named. `scale` is the global factor of the paper (10 % on YuMi, which is PFL-safe at full speed);
it may only lower the limits (0 < scale <= 1): to raise them, load a table of your own.

    model = ContactModel("quasi-static", area={"hand": 1e-4}, scale=0.1)
    c, h = model.arrays(cloud.labels, cloud.regions)      # per point, for cobotsafe.scale
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from .checks import real
from .regions import CONTACTS, BodyRegion, body_regions

Contact = Union[str, Mapping[str, str]]


def _check_names(what: str, names, table: Mapping[str, BodyRegion]) -> None:
    bad = [n for n in names if n not in table]
    if bad:
        raise ValueError(f"{what} names region {bad[0]!r}, which is not in the body-region table: expected one of "
                         f"{', '.join(table)}")


@dataclass(frozen=True)
class ContactModel:
    """How a contact with each body region is evaluated (SI units).

    contact : "quasi-static" (default, the conservative one: clamped, 1/m_H = 0, as in the paper),
              "transient", or a mapping region -> type (regions it leaves out are quasi-static).
    area    : contact area [m^2] > 0 for all regions (a number) or per region (a mapping); where
              given, F_eff = min(F_max, p_max * area). None: force limits only.
    pressure_site : region -> sub-area whose pressure limit applies (default: the region's lowest).
    scale   : global factor on F_eff [-], 0 < scale <= 1 (the paper used 0.1 on YuMi).
    table   : body-region table (default cobotsafe.body_regions(); or cobotsafe.regions.load_table(path)).
    """

    contact: Contact = "quasi-static"
    area: Union[None, float, Mapping[str, float]] = None
    pressure_site: Mapping[str, str] = field(default_factory=dict)
    scale: float = 1.0
    table: Optional[Mapping[str, BodyRegion]] = None

    def __post_init__(self):
        table = dict(body_regions() if self.table is None else self.table)
        if not table or not all(isinstance(r, BodyRegion) for r in table.values()):
            raise ValueError("ContactModel.table must map region names to cobotsafe.BodyRegion records")
        object.__setattr__(self, "table", table)
        if isinstance(self.contact, str):
            if self.contact not in CONTACTS:
                raise ValueError(f"ContactModel.contact = {self.contact!r}: expected one of "
                                 f"{', '.join(map(repr, CONTACTS))} or a mapping region -> contact type")
        elif isinstance(self.contact, Mapping):
            _check_names("ContactModel.contact", self.contact, table)
            for name, kind in self.contact.items():
                if kind not in CONTACTS:
                    raise ValueError(f"ContactModel.contact[{name!r}] = {kind!r}: expected one of "
                                     f"{', '.join(map(repr, CONTACTS))}")
            object.__setattr__(self, "contact", dict(self.contact))
        else:
            raise ValueError(f"ContactModel.contact is a {type(self.contact).__name__}: expected a contact type or "
                             f"a mapping region -> contact type")
        if self.area is not None:
            areas = self.area if isinstance(self.area, Mapping) else {n: self.area for n in table}
            if isinstance(self.area, Mapping):
                _check_names("ContactModel.area", areas, table)
            for name, a in areas.items():
                expect = "a finite area > 0 [m^2]"
                if not (math.isfinite(real(f"ContactModel.area[{name!r}]", a, expect)) and a > 0):
                    raise ValueError(f"ContactModel.area[{name!r}] = {a!r} m^2: expected {expect}")
                if not table[name].pressure:
                    raise ValueError(f"ContactModel.area[{name!r}] is given but region {name!r} lists no pressure "
                                     f"limit in the table")
            object.__setattr__(self, "area", {n: float(a) for n, a in areas.items()})
        _check_names("ContactModel.pressure_site", self.pressure_site, table)
        for name, site in self.pressure_site.items():
            table[name].pressure_limit("quasi-static", site)  # raises naming the region and the sub-areas
        object.__setattr__(self, "pressure_site", dict(self.pressure_site))
        expect = "0 < scale <= 1 (a factor that lowers the limits; load a table of your own to raise them)"
        s = real("ContactModel.scale", self.scale, expect)
        if not (math.isfinite(s) and 0.0 < s <= 1.0):
            raise ValueError(f"ContactModel.scale = {self.scale!r}: expected {expect}")
        object.__setattr__(self, "scale", s)

    # -- per region -----------------------------------------------------------------------------
    def region(self, name: str) -> BodyRegion:
        if name not in self.table:
            raise ValueError(f"region {name!r} is not in the body-region table: expected one of {', '.join(self.table)}")
        return self.table[name]

    def contact_of(self, name: str) -> str:
        """The contact type the limits of region `name` are evaluated for (after the head's fallback)."""
        requested = self.contact if isinstance(self.contact, str) else self.contact.get(name, "quasi-static")
        return self.region(name).effective_contact(requested)

    def force(self, name: str) -> float:
        """[N] F_eff = scale * min(F_max, p_max * A) of region `name`."""
        reg, contact = self.region(name), self.contact_of(name)
        f = reg.force_limit(contact)
        if self.area is not None and name in self.area:
            f = min(f, reg.pressure_limit(contact, self.pressure_site.get(name)) * self.area[name])
        return self.scale * f

    def c(self, name: str) -> float:
        """[sqrt(N*m)] c = F_eff / sqrt(k) of region `name`."""
        return self.force(name) / math.sqrt(self.region(name).k)

    def inv_mass(self, name: str) -> float:
        """[1/kg] 1/m_H of region `name`: 0 when clamped (quasi-static)."""
        return self.region(name).inv_mass(self.contact_of(name))

    def coefficients(self, regions: Sequence[str]) -> Tuple[np.ndarray, np.ndarray]:
        """(c [sqrt(N*m)], 1/m_H [1/kg]) for each name of `regions` (label code i -> regions[i])."""
        _check_names("the cloud's region list", regions, self.table)
        return (np.array([self.c(n) for n in regions], dtype=np.float64),
                np.array([self.inv_mass(n) for n in regions], dtype=np.float64))

    # -- per point ------------------------------------------------------------------------------
    def arrays(self, labels, regions: Optional[Sequence[str]] = None) -> Tuple[np.ndarray, np.ndarray]:
        """Per-point (c (N,) [sqrt(N*m)], inv_human_mass (N,) [1/kg]) for cobotsafe.scale.

        labels: (N,) integer codes into `regions` (default: the table's names in order) or region names.
        Raises ValueError naming the first point whose label is outside the table.
        """
        names = tuple(self.table) if regions is None else tuple(regions)
        lab = np.asarray(labels)
        if lab.ndim != 1:
            raise ValueError(f"labels has shape {lab.shape}: expected (N,)")
        if lab.dtype.kind in "US":  # region names
            uniq, codes = np.unique(lab, return_inverse=True)
            for j, name in enumerate(uniq):
                if str(name) not in self.table:
                    i = int(np.flatnonzero(codes == j)[0])
                    raise ValueError(f"point {i} has region {str(name)!r}, which is not in the body-region table: "
                                     f"expected one of {', '.join(self.table)}")
            c, h = self.coefficients([str(n) for n in uniq])
            return c[codes], h[codes]
        if lab.dtype.kind not in "iu":
            raise ValueError(f"labels have dtype {lab.dtype}: expected integer region codes or region names")
        bad = np.flatnonzero((lab < 0) | (lab >= len(names)))
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"point {i} has label {int(lab[i])}, outside the region table (0..{len(names) - 1}: "
                             f"{', '.join(names)})")
        c, h = self.coefficients(names)
        return c[lab], h[lab]

    def describe(self) -> str:
        """A printable table: per region the contact type used, F_eff [N], k [N/m], c [sqrt(N*m)], 1/m_H [1/kg]."""
        rows = [f"{'region':<16} {'contact':<13} {'F_eff [N]':>10} {'k [N/m]':>10} {'c [sqrt(N m)]':>14} "
                f"{'1/m_H [1/kg]':>13}"]
        for name, reg in self.table.items():
            rows.append(f"{name:<16} {self.contact_of(name):<13} {self.force(name):10.2f} {reg.k:10.0f} "
                        f"{self.c(name):14.4f} {self.inv_mass(name):13.4f}")
        return "\n".join(rows)

