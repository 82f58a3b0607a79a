"""ISO/TS 15066 body-region table, user tables (TOML, CSV) and the contact model, against the
standard's numbers typed in from Tables A.2/A.3 (human_reference.ISO_TS_15066) and hand computation."""

from __future__ import annotations

import math

import numpy as np
import pytest

import cobotsafe as cs
from cobotsafe.contact import ContactModel
from cobotsafe.regions import load_table, region_names

from human_reference import ISO_TS_15066


def test_table_equals_the_standard():
    regions = cs.body_regions()
    assert tuple(regions) == tuple(ISO_TS_15066)
    for name, (force, pressure, k_n_per_mm, mass, transient) in ISO_TS_15066.items():
        r = regions[name]
        assert r.force == force                                   # [N]
        assert r.k == k_n_per_mm * 1e3                            # N/mm -> N/m
        assert r.mass == mass                                     # [kg]
        assert dict(r.pressure) == {site: p * 1e4 for site, p in pressure.items()}  # N/cm^2 -> Pa
        assert r.transient_factor == 2.0
        assert r.transient_allowed is transient


def test_derived_c_and_mass():
    regions = cs.body_regions()
    assert regions["upper_arm"].c() == pytest.approx(150 / math.sqrt(30000), rel=1e-15)
    assert regions["upper_arm"].c() == pytest.approx(0.866, abs=5e-4)
    assert regions["upper_arm"].c(contact="quasi-static") == regions["upper_arm"].c()
    for name, (force, _, k, mass, transient) in ISO_TS_15066.items():
        r = regions[name]
        assert r.c() == pytest.approx(force / math.sqrt(k * 1e3), rel=1e-15)
        assert r.inv_mass("quasi-static") == 0.0
        if transient:
            assert r.c("transient") == pytest.approx(2 * force / math.sqrt(k * 1e3), rel=1e-15)
            assert r.inv_mass("transient") == pytest.approx(1 / mass, rel=1e-15)
        else:  # the head: no transient limits in the standard -> evaluated as quasi-static, never relaxed
            assert r.c("transient") == r.c()
            assert r.inv_mass("transient") == 0.0
    assert regions["hand"].pressure_limit() == 190e4          # the lowest hand sub-area [Pa]
    assert regions["hand"].pressure_limit("transient", "palm_dominant") == 2 * 260e4
    with pytest.raises(ValueError, match="contact = 'elastic'"):
        regions["hand"].c("elastic")
    with pytest.raises(ValueError, match="no pressure sub-area 'elbow'"):
        regions["hand"].pressure_limit(site="elbow")


# ---------------------------------------------------------------------------------------------
# User tables
# ---------------------------------------------------------------------------------------------
def _toml(regions: dict) -> str:
    lines = ['standard = "a lab table"', "transient_factor = 2.0", ""]
    for name, rec in regions.items():
        lines.append(f"[regions.{name}]")
        for key, value in rec.items():
            if isinstance(value, dict):
                inner = ", ".join(f"{k} = {v!r}" for k, v in value.items())
                lines.append(f"{key} = {{ {inner} }}")
            elif isinstance(value, bool):
                lines.append(f"{key} = {'true' if value else 'false'}")
            elif isinstance(value, str):
                lines.append(f'{key} = "{value}"')
            else:
                lines.append(f"{key} = {value!r}")
        lines.append("")
    return "\n".join(lines)


def _standard_records() -> dict:
    out = {}
    for name, (force, pressure, k, mass, transient) in ISO_TS_15066.items():
        rec = {"force_n": float(force), "spring_constant_n_per_m": k * 1e3, "effective_mass_kg": float(mass),
               "pressure_pa": {s: p * 1e4 for s, p in pressure.items()}}
        if not transient:
            rec["transient"] = False
        out[name] = rec
    return out


def _csv(records: dict) -> str:
    sites = sorted({s for rec in records.values() for s in rec.get("pressure_pa", {})})
    cols = ["name", "force_n", "spring_constant_n_per_m", "effective_mass_kg", "transient"] + \
        [f"pressure_pa.{s}" for s in sites]
    rows = ["# a lab's limits, SI units", ",".join(cols)]
    for name, rec in records.items():
        cells = [name, repr(rec["force_n"]), repr(rec["spring_constant_n_per_m"]), repr(rec["effective_mass_kg"]),
                 "false" if rec.get("transient") is False else ""]
        cells += [repr(rec.get("pressure_pa", {})[s]) if s in rec.get("pressure_pa", {}) else "" for s in sites]
        rows.append(",".join(cells))
    return "\n".join(rows) + "\n"


@pytest.mark.parametrize("fmt", ["toml", "csv"])
def test_user_table_round_trip(tmp_path, fmt):
    records = _standard_records()
    path = tmp_path / f"table.{fmt}"
    path.write_text(_toml(records) if fmt == "toml" else _csv(records))
    table = load_table(path)
    standard = cs.body_regions()
    assert tuple(table) == tuple(standard)
    for name in standard:
        a, b = table[name], standard[name]
        assert (a.force, a.k, a.mass, dict(a.pressure), a.transient_factor, a.transient_allowed) == \
            (b.force, b.k, b.mass, dict(b.pressure), b.transient_factor, b.transient_allowed)


def test_partial_table_and_its_use(tmp_path):
    records = {"hand": {"force_n": 70.0, "spring_constant_n_per_m": 75e3, "effective_mass_kg": 0.6}}
    path = tmp_path / "hand.toml"
    path.write_text(_toml(records))
    with pytest.raises(ValueError, match="missing: a complete table"):
        load_table(path)
    table = load_table(path, complete=False)
    model = ContactModel(table=table)
    assert model.c("hand") == pytest.approx(70 / math.sqrt(75e3))
    with pytest.raises(ValueError, match="not in the body-region table"):
        model.arrays(np.array([0]), ("face",))


BAD_TABLES = [
    ({"elbow": {"force_n": 1.0, "spring_constant_n_per_m": 1.0, "effective_mass_kg": 1.0}},
     r"line 4: regions.elbow: unknown region name 'elbow'"),
    ({"hand": {"force_n": -140.0, "spring_constant_n_per_m": 75e3, "effective_mass_kg": 0.6}},
     r"line 5: regions.hand.force_n = -140.0: expected a finite number > 0"),
    ({"hand": {"force_n": 140.0, "spring_constant_n_per_m": -75e3, "effective_mass_kg": 0.6}},
     r"line 6: regions.hand.spring_constant_n_per_m = -75000.0: expected a finite number > 0"),
    ({"hand": {"force_n": 140.0, "effective_mass_kg": 0.6}},
     r"line 4: regions.hand: missing field 'spring_constant_n_per_m'"),
    ({"hand": {"force_n": 140.0, "spring_constant_n_per_m": 75e3, "effective_mass_kg": 0.6, "forse_n": 1.0}},
     r"unknown field\(s\) forse_n"),
    ({"hand": {"force_n": 140.0, "spring_constant_n_per_m": 75e3, "effective_mass_kg": 0.6,
               "pressure_pa": {"palm": 0.0}}}, r"regions.hand.pressure_pa.palm = 0.0: expected a finite number > 0"),
    ({"hand": {"force_n": 140.0, "spring_constant_n_per_m": 75e3, "effective_mass_kg": float("nan")}},
     r"regions.hand.effective_mass_kg = nan"),
]


@pytest.mark.parametrize("records, message", BAD_TABLES)
def test_bad_toml_tables(tmp_path, records, message):
    path = tmp_path / "bad.toml"
    path.write_text(_toml(records))
    with pytest.raises(ValueError, match=message) as err:
        load_table(path, complete=False)
    assert str(path) in str(err.value)


def test_bad_files(tmp_path):
    bad = tmp_path / "broken.toml"
    bad.write_text("[regions.hand]\nforce_n = \n")
    with pytest.raises(ValueError, match=r"broken.toml: not valid TOML: .*line 2"):
        load_table(bad)
    with pytest.raises(ValueError, match="does not exist"):
        load_table(tmp_path / "missing.toml")
    other = tmp_path / "table.json"
    other.write_text("{}")
    with pytest.raises(ValueError, match="unknown extension '.json'"):
        load_table(other)
    top = tmp_path / "top.toml"
    top.write_text("units = 'SI'\n" + _toml(_standard_records()))
    with pytest.raises(ValueError, match=r"unknown key\(s\) units"):
        load_table(top)


BAD_CSV = [
    ("name,force_n,spring_constant_n_per_m,effective_mass_kg\nhand,140,75000\n", r"line 2: 3 cells, expected 4"),
    ("name,force_n,spring_constant_n_per_m,effective_mass_kg\nhand,abc,75000,0.6\n",
     r"line 2: regions.hand.force_n = 'abc': expected a number"),
    ("name,force_n,spring_constant_n_per_m,effective_mass_kg\nhand,140,-1,0.6\n",
     r"line 2: regions.hand.spring_constant_n_per_m = -1.0: expected a finite number > 0"),
    ("name,force_n,spring_constant_n_per_m,effective_mass_kg\nhand,140,,0.6\n",
     r"line 2: regions.hand: missing field 'spring_constant_n_per_m'"),
    ("name,force_n,stiffness,effective_mass_kg\nhand,140,1,0.6\n", r"line 1: unknown column 'stiffness'"),
    ("name,force_n,spring_constant_n_per_m,effective_mass_kg\nhand,140,75000,0.6\nhand,140,75000,0.6\n",
     r"line 3: region 'hand' appears twice \(first on line 2\)"),
    ("name,force_n,spring_constant_n_per_m,effective_mass_kg\nwrist,140,75000,0.6\n",
     r"line 2: regions.wrist: unknown region name 'wrist'"),
    ("name,force_n,spring_constant_n_per_m,effective_mass_kg,transient\nhand,140,75000,0.6,maybe\n",
     r"line 2: regions.hand.transient = 'maybe': expected true or false"),
]


@pytest.mark.parametrize("text, message", BAD_CSV)
def test_bad_csv_tables(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        load_table(path, complete=False)


# ---------------------------------------------------------------------------------------------
# Contact model
# ---------------------------------------------------------------------------------------------
def test_contact_model_numbers():
    # hand, transient, 1 cm^2: min(2 * 140 N, 2 * 190 N/cm^2 * 1 cm^2) = 280 N, times 0.1
    m = ContactModel("transient", area={"hand": 1e-4, "chest": 0.5e-4}, scale=0.1)
    assert m.force("hand") == pytest.approx(0.1 * min(280.0, 2 * 190e4 * 1e-4))
    # chest, 0.5 cm^2: pressure bound 2 * 120 N/cm^2 * 0.5 cm^2 = 120 N < 280 N
    assert m.force("chest") == pytest.approx(0.1 * 120.0)
    assert m.c("chest") == pytest.approx(0.1 * 120.0 / math.sqrt(25e3))
    assert m.inv_mass("chest") == pytest.approx(1 / 40)
    assert m.force("face") == pytest.approx(0.1 * 65.0)       # head: quasi-static even under "transient"
    assert m.inv_mass("face") == 0.0
    site = ContactModel(area={"hand": 1e-4}, pressure_site={"hand": "forefinger_pad_dominant"})
    assert site.force("hand") == pytest.approx(min(140.0, 300e4 * 1e-4))
    mixed = ContactModel({"hand": "transient"})
    assert mixed.contact_of("hand") == "transient" and mixed.contact_of("chest") == "quasi-static"
    print(ContactModel().describe())


def test_contact_model_arrays():
    m = ContactModel()
    names = region_names()
    labels = np.array([names.index("upper_arm"), names.index("face"), names.index("upper_arm")])
    c, h = m.arrays(labels)
    assert np.allclose(c, [150 / math.sqrt(30e3), 65 / math.sqrt(75e3), 150 / math.sqrt(30e3)], rtol=1e-15)
    assert np.all(h == 0.0)
    c2, _ = m.arrays(np.array(["upper_arm", "face", "upper_arm"]))
    assert np.array_equal(c, c2)
    with pytest.raises(ValueError, match=r"point 2 has label 12, outside the region table \(0..11"):
        m.arrays(np.array([0, 1, 12]))
    with pytest.raises(ValueError, match=r"point 1 has label -1"):
        m.arrays(np.array([0, -1]))
    with pytest.raises(ValueError, match=r"point 1 has region 'elbow'"):
        m.arrays(np.array(["hand", "elbow"]))


@pytest.mark.parametrize("kwargs, message", [
    (dict(scale=1.5), r"scale = 1.5: expected 0 < scale <= 1"),
    (dict(scale=0.0), r"scale = 0.0"),
    (dict(area=-1e-4), r"area\['skull_forehead'\] = -0.0001 m\^2: expected a finite area > 0"),
    (dict(area={"wrist": 1e-4}), r"ContactModel.area names region 'wrist'"),
    (dict(contact="elastic"), r"contact = 'elastic'"),
    (dict(contact={"hand": "soft"}), r"contact\['hand'\] = 'soft'"),
    (dict(pressure_site={"hand": "elbow"}), r"no pressure sub-area 'elbow'"),
])
def test_contact_model_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ContactModel(**kwargs)
