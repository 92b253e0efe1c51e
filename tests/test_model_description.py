"""The built FMUs' modelDescription.xml is complete, and system.ssp agrees with it.

Header (version, copyright, license, author), a description on every variable,
a BaseUnit on every unit (its factor checked against the definitions of the
foot, the pound and the standard gravity, not against our table), degree
display units on the angles, a DefaultExperiment; the SSD's connectors carry
exactly the FMUs' units.
"""
import math
import tomllib
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

import fmi_units
from fmus.framework import units as fmu_units
from fmus.framework.model_description import add_unit_definitions
from hypersonic.components.experiment import SEED_CLIMB
from hypersonic.components.ports import Port
from orchestrator import units as master_units
from studies.parameter_sets import GUIDED_STOP, STEP

ROOT = Path(__file__).resolve().parents[1]
SSD_NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon"}
BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

# Independent of fmi_units: the definitions (international foot,
# avoirdupois pound, standard gravity) and, for each unit string the FMUs use,
# its exponents written out by hand.
FT, LB, G0 = 0.3048, 0.45359237, 9.80665
LBF = LB * G0                 # N
SLUG = LBF / FT               # kg (1 lbf = 1 slug * 1 ft/s2)
EXPECTED = {  # unit: (factor, {base: exponent})
    "1": (1.0, {}), "1/s": (1.0, {"s": -1}), "1/s2": (1.0, {"s": -2}),
    "1/rad2": (1.0, {"rad": -2}), "s": (1.0, {"s": 1}), "s2/rad2": (1.0, {"s": 2, "rad": -2}),
    "s/rad": (1.0, {"s": 1, "rad": -1}),
    "rad": (1.0, {"rad": 1}), "rad/s": (1.0, {"rad": 1, "s": -1}),
    "rad/s2": (1.0, {"rad": 1, "s": -2}),
    "ft": (FT, {"m": 1}), "ft/s": (FT, {"m": 1, "s": -1}), "ft/s2": (FT, {"m": 1, "s": -2}),
    "ft/s3": (FT, {"m": 1, "s": -3}), "s2/ft2": (1 / FT**2, {"m": -2, "s": 2}),
    "lbf/ft2": (LBF / FT**2, {"kg": 1, "m": -1, "s": -2}),
    "ft2/slug": (FT**2 / SLUG, {"m": 2, "kg": -1}), "ft/slug": (FT / SLUG, {"m": 1, "kg": -1}),
    "ft2/(slug.s)": (FT**2 / SLUG, {"m": 2, "kg": -1, "s": -1}),
}


def model_description(fmu: Path) -> ET.Element:
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def base_units(root: ET.Element, prefix: str = "") -> dict[str, dict[str, str]]:
    """{unit name: its BaseUnit's attributes} (KeyError when one has none)."""
    found = {}
    for unit in root.iter(f"{prefix}Unit"):
        base = unit.find(f"{prefix}BaseUnit")
        assert base is not None, f"unit {unit.get('name')} has no BaseUnit"
        found[unit.get("name")] = dict(base.attrib)
    return found


@pytest.fixture(scope="module")
def descriptions(project_fmus):
    return {name: model_description(fmu) for name, fmu in project_fmus.items()}


def test_header_is_the_projects_version_copyright_license_and_author(descriptions):
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    license_text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    copyright_line = next(line for line in license_text.splitlines() if line.startswith("Copyright"))
    assert project["license"] == "MIT" and license_text.startswith("MIT License")
    for name, root in descriptions.items():
        assert root.get("version") == project["version"], name
        assert root.get("license") == "MIT", name
        assert root.get("copyright") == copyright_line, name
        assert root.get("author") == project["authors"][0]["name"] != project["name"], name


def test_every_variable_has_a_description(descriptions):
    for name, root in descriptions.items():
        variables = root.find("ModelVariables")
        missing = [v.get("name") for v in variables if not (v.get("description") or "").strip()]
        assert len(variables) > 30 and missing == [], (name, missing)


def test_every_unit_has_its_base_unit_with_the_right_factor(descriptions):
    seen = set()
    for name, root in descriptions.items():
        for unit, base in base_units(root).items():
            seen.add(unit)
            assert unit in EXPECTED, f"{name}: unit {unit} has no independent check here"
            factor, exponents = EXPECTED[unit]
            assert {k: int(v) for k, v in base.items() if k != "factor"} == exponents, (name, unit)
            assert float(base.get("factor", "1")) == pytest.approx(factor, rel=1e-14), (name, unit)
            # the master parses with the same parser (for FMUs without BaseUnits)
            parsed = master_units.parse(unit)
            assert parsed is not None, unit
            assert dict(zip(BASE, parsed.exponents)) == {k: exponents.get(k, 0) for k in BASE}
            assert parsed.factor == pytest.approx(factor, rel=1e-14)
    assert {"lbf/ft2", "ft2/(slug.s)", "ft2/slug", "ft/slug", "rad/s2"} <= seen


def test_the_modal_coordinates_are_declared_dimensionless(descriptions):
    plant = {v.get("name"): v for v in descriptions["plant"].find("ModelVariables")}
    for i in (1, 2, 3):
        assert plant[f"eta{i}"].find("Real").get("unit") == "1"
        assert plant[f"eta{i}_dot"].find("Real").get("unit") == "1/s"
        assert "declared dimensionless" in plant[f"eta{i}"].get("description")


def test_angles_display_in_degrees(descriptions):
    deg = 180.0 / math.pi
    angle_units = {"rad": "deg", "rad/s": "deg/s", "rad/s2": "deg/s2"}
    count = 0
    for name, root in descriptions.items():
        display = {}
        for unit in root.iter("Unit"):
            shown = unit.findall("DisplayUnit")
            if unit.get("name") in angle_units:
                assert [d.get("name") for d in shown] == [angle_units[unit.get("name")]]
                assert float(shown[0].get("factor")) == pytest.approx(deg, rel=1e-15)
                display[unit.get("name")] = shown[0].get("name")
            else:
                assert shown == [], (name, unit.get("name"))
        for variable in root.find("ModelVariables"):
            real = variable.find("Real")
            if real is not None and real.get("unit") in angle_units:
                assert real.get("displayUnit") == display[real.get("unit")], variable.get("name")
                count += 1
            elif real is not None:
                assert real.get("displayUnit") is None, variable.get("name")
    assert count > 20


def test_default_experiment_is_the_seeds_climb(descriptions):
    assert (SEED_CLIMB.start_time, SEED_CLIMB.stop_time, SEED_CLIMB.step_size) == (0.0, 300.0, 0.02)
    assert (STEP, GUIDED_STOP) == (SEED_CLIMB.step_size, SEED_CLIMB.stop_time)  # one place
    for name, root in descriptions.items():
        experiment = root.find("DefaultExperiment")
        assert experiment is not None, name
        assert {k: float(v) for k, v in experiment.attrib.items()} == {
            "startTime": 0.0, "stopTime": 300.0, "stepSize": 0.02}, name


def test_ssd_connectors_carry_exactly_the_fmus_units(built_system, descriptions):
    with zipfile.ZipFile(built_system) as z:
        ssd = ET.fromstring(z.read("SystemStructure.ssd"))
    fmu_bases = {}
    for root in descriptions.values():
        fmu_bases.update(base_units(root))
    ssd_bases = base_units(ssd, "{%s}" % SSD_NS["ssc"])
    checked = 0
    for component in ssd.iterfind(".//ssd:Component", SSD_NS):
        variables = {v.get("name"): v for v in descriptions[component.get("name")].find("ModelVariables")}
        for connector in component.iterfind("ssd:Connectors/ssd:Connector", SSD_NS):
            variable = variables[connector.get("name")]
            real = variable.find("Real")
            declared = real.get("unit") if real is not None else None
            type_node = connector[0]
            assert type_node.get("unit") == declared, (component.get("name"), connector.get("name"))
            checked += declared is not None
    assert checked > 250
    # every unit a connector names is defined, with the FMUs' BaseUnit, and no other
    assert ssd_bases == fmu_bases


def test_unit_parser_refuses_what_base_unit_cannot_express():
    with pytest.raises(fmi_units.UnitError, match="not an integer"):
        fmi_units.base_unit("ft.slug0.5")
    with pytest.raises(fmi_units.UnitError, match="unknown symbol 'furlong'"):
        fmi_units.base_unit("furlong/s")
    with pytest.raises(fmi_units.UnitError, match="at most one denominator"):
        fmi_units.base_unit("m/s/s")
    with pytest.raises(fmi_units.UnitError, match="offset"):
        fmi_units.base_unit("degC/s")
    assert fmi_units.base_unit("degC").offset == 273.15
    assert fmi_units.base_unit("kg*m/s^2") == fmi_units.base_unit("N")
    assert master_units.parse("m/s/s") is None  # the master's form of the refusal
    assert fmu_units.display_unit("rad/s2") == ("deg/s2", 180.0 / math.pi)
    assert fmu_units.display_unit("1/rad2") is None and fmu_units.display_unit("s2/rad2") is None
    # the builder refuses the FMU rather than write a unit without BaseUnit
    root = ET.fromstring("<fmiModelDescription><CoSimulation/><ModelVariables/>"
                         "</fmiModelDescription>")
    with pytest.raises(fmi_units.UnitError, match="slug0.5"):
        add_unit_definitions(root, (Port("eta", "output", unit="ft.slug0.5"),))


def test_header_from_the_installed_metadata_outside_a_checkout(tmp_path, monkeypatch):
    """Built from an installed wheel (no pyproject.toml beside the packages): the
    distribution's metadata and licence file; neither: a LookupError naming why."""
    from importlib import metadata

    import fmus.build as project_build

    info = tmp_path / "hypersonic_guidance-9.8.7.dist-info"
    (info / "licenses").mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.4\nName: hypersonic-guidance\n"
                                   "Version: 9.8.7\nAuthor: hypersonic-guidance developers\n"
                                   "License-Expression: MIT\n", encoding="utf-8")
    (info / "licenses" / "LICENSE").write_text("MIT License\n\nCopyright (c) 2031 someone\n",
                                               encoding="utf-8")
    monkeypatch.setattr(project_build, "CHECKOUT", tmp_path)  # no pyproject.toml there
    monkeypatch.setattr(project_build.metadata, "distribution",
                        lambda name: metadata.PathDistribution(info))
    assert project_build.project_header() == {
        "version": "9.8.7", "copyright": "Copyright (c) 2031 someone", "license": "MIT",
        "author": "hypersonic-guidance developers"}

    def missing(name):
        raise metadata.PackageNotFoundError(name)

    monkeypatch.setattr(project_build.metadata, "distribution", missing)
    with pytest.raises(LookupError, match="not a hypersonic-guidance checkout"):
        project_build.project_header()
