"""docs/scenes.md against the scene-file parser: every key the parser accepts is documented in the section it
belongs to (for sections with kinds, under its kind), every kind, law, model and solver name is listed, and every
row of the error table is the message `parse_scene` raises for that change. No simulation: this runs in seconds.

The accepted keys are read from the parser's own tables (`jtether._scene_file._SCHEMA`, `_TOP_LEVEL`,
`_FREE_SECTIONS`, `_LAWS`); the accepted model and solver names from the messages the code raises for an unknown
name. The error table's inputs are the `CASES` below, keyed by the table's "change" column: a row without an input
here, or an input without a row, fails."""

import json
import math
import re
from pathlib import Path

import pytest

import jtether as jt
from jtether import _scene_file

DOC_PATH = Path(__file__).resolve().parents[1] / "docs" / "scenes.md"
DOC = DOC_PATH.read_text()


# -- reading the doc ----------------------------------------------------------------------------------------------


def _sections(doc: str) -> dict[str, str]:
    """'## `[name]`…' sections by name, plus 'top' for '## Top level' (each up to the next '## ' header)."""
    out: dict[str, str] = {}
    for part in re.split(r"(?m)^(?=## )", doc):
        header = part.split("\n", 1)[0]
        m = re.match(r"## `\[([\w.]+)\]`", header)
        if m:
            out[m.group(1)] = part
        elif header.startswith("## Top level"):
            out["top"] = part
    return out


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _ticked(text: str) -> set[str]:
    """Every `code` span of `text` outside fenced blocks, with surrounding quotes removed, as written and split at
    ', ' (and x for a span `kind = "x"`)."""
    names = set()
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    for span in re.findall(r"`([^`]+)`", text):
        names.add(span.strip('"'))
        names.update(s.strip().strip('"') for s in span.split(","))
        names.update(re.findall(r'^kind = "(\w+)"$', span))
    return names


def _documented_for_kind(section_text: str, kind: str | None) -> set[str]:
    """The keys documented for `kind` in a section: in the first column of a table row whose first column names the
    kind (or 'all …'), or that has no kind column; or anywhere in a '### …' subsection whose header names the kind."""
    keys: set[str] = set()
    subsections = re.split(r"(?m)^(?=### )", section_text)
    for sub in subsections:
        header = sub.split("\n", 1)[0]
        if kind is not None and header.startswith("### ") and re.search(rf'`kind = "{kind}"`', header):
            keys |= _ticked(sub)
    for line in section_text.splitlines():
        if not line.startswith("|") or set(line) <= set("|-: "):
            continue
        cells = _cells(line)
        if kind is None:
            keys |= _ticked(cells[0])
        elif len(cells) > 1 and (kind in _ticked(cells[0]) or cells[0].lower().startswith("all")):
            keys |= _ticked(cells[1])
    return keys


SECTIONS = _sections(DOC)


# -- every key the parser accepts is documented -------------------------------------------------------------------


def _schema_items():
    for section, kinds in _scene_file._SCHEMA.items():
        for kind, (required, optional) in kinds.items():
            for key in sorted(required | optional):
                yield section, kind, key


@pytest.mark.parametrize("section", sorted(_scene_file._SCHEMA))
def test_every_section_has_its_own_part(section):
    assert section in SECTIONS, f"docs/scenes.md has no '## `[{section}]`' section"


@pytest.mark.parametrize("section,kind,key", list(_schema_items()))
def test_every_schema_key_is_documented(section, kind, key):
    documented = _documented_for_kind(SECTIONS.get(section, ""), kind)
    where = f"[{section}]" + (f" kind {kind!r}" if kind else "")
    assert key in documented, f"docs/scenes.md does not document the key {section}.{key} for {where}"


@pytest.mark.parametrize("kind,key", [(k, key) for k, (req, opt) in _scene_file._FORCE_SCHEMA.items()
                                      for key in sorted(req | opt)])
def test_every_force_key_is_documented(kind, key):
    documented = _documented_for_kind(SECTIONS.get("end_body.force", ""), kind)
    assert key in documented, f"docs/scenes.md does not document the key force.{key} for force kind {kind!r}"
    assert kind in _ticked(SECTIONS["end_body.force"]), f"docs/scenes.md does not list force kind {kind!r}"


@pytest.mark.parametrize("kind,key", [(k, key) for k, (req, opt) in _scene_file._CURRENT_SCHEMA.items()
                                      for key in sorted(req | opt)])
def test_every_current_key_is_documented(kind, key):
    documented = _documented_for_kind(SECTIONS.get("tether", ""), kind)
    assert key in documented, f"docs/scenes.md does not document the key tether.current.{key} for kind {kind!r}"


@pytest.mark.parametrize("section,kind", [(s, k) for s, ks in _scene_file._SCHEMA.items() for k in ks if k])
def test_every_kind_is_documented(section, kind):
    assert kind in _ticked(SECTIONS.get(section, "")), f"docs/scenes.md does not list {section}.kind = {kind!r}"


def test_top_level_keys_and_sections_are_documented():
    top = _ticked(SECTIONS.get("top", ""))
    for key in sorted(_scene_file._TOP_LEVEL):
        assert key in top, f"top-level key {key!r} is not documented in '## Top level'"
    for section in sorted(set(_scene_file._SCHEMA) | _scene_file._FREE_SECTIONS):
        assert f"[{section}]" in top, f"section [{section}] is not listed in '## Top level'"


def test_every_law_is_documented():
    documented = _ticked(SECTIONS["tether"])
    for law in sorted(_scene_file._LAWS):
        assert law in documented, f"tether.law = {law!r} is not documented"


def _accepted_from_message(call) -> list[str]:
    with pytest.raises(ValueError) as info:
        call()
    accepted = str(info.value).split("accepted:", 1)[1]
    return re.findall(r"'([^']+)'", accepted)


def _run_row(key: str) -> str:
    rows = [line for line in SECTIONS["run"].splitlines() if line.startswith("|") and _cells(line)[0] == f"`{key}`"]
    assert rows, f"the [run] table has no row for `{key}`"
    return rows[0]


def test_every_model_name_is_documented():
    # The model registry is the one list of models (a new model registers itself): every spec it accepts is in
    # the [run] table, and the code's "accepted: …" message is that same list.
    names = [usage for entry in jt.registered_models() for usage in entry.usages]
    assert "bead:N" in names and "dumbbell" in names
    assert _accepted_from_message(lambda: jt.model_from_spec("spaghetti")) == names
    documented = _ticked(_run_row("model"))
    for name in names:
        assert name in documented, f"run.model {name!r} (accepted by the code) is not in the [run] table"


def test_every_solver_name_is_documented():
    scene = _scene_file.parse_scene(_toml(_base())).scene
    names = _accepted_from_message(lambda: jt.simulate(scene, "dumbbell", t1=1.0, solver="euler"))
    assert "auto" in names and "rk4" in names
    documented = _ticked(_run_row("solver"))
    for name in names:
        assert name in documented, f"run.solver {name!r} (accepted by the code) is not in the [run] table"


# -- the error table ----------------------------------------------------------------------------------------------


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(v)


def _toml(data: dict) -> str:
    lines = [f"{k} = {_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines.extend(f"{kk} = {_value(vv)}" for kk, vv in v.items())
    return "\n".join(lines) + "\n"


def _base() -> dict:
    """The valid scene the error table starts from (the one docs/scenes.md names above the table)."""
    return {
        "field": {"kind": "hill", "altitude": 400e3},
        "tether": {"length": 1000.0, "density": 1e-4, "EA": 1e4},
        "end_body": {"mass": 50.0},
    }


def _with(**changes):
    """The base scene with `section={key: value}` merged in; a value None deletes the key, a section None the
    section, and a non-dict value replaces the section."""
    def build():
        data = _base()
        for section, change in changes.items():
            if change is None:
                data.pop(section, None)
            elif isinstance(change, dict):
                table = data.setdefault(section, {})
                for key, value in change.items():
                    if value is None:
                        table.pop(key, None)
                    else:
                        table[key] = value
            else:
                data[section] = change
        return data
    return build


NODES = {"kind": "nodes", "positions": [[0.0, 0.0, 1000.0], [0.0, 0.0, 0.0]],
         "velocities": [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]}
UNIFORM = {"kind": "uniform", "rate": 1.0, "final_length": 2000.0}
EXPONENTIAL = {"kind": "exponential", "kappa": 3.4e-4, "final_length": 2000.0}
PROFILE = {"kind": "profile", "duration": 3000.0, "final_length": 2000.0}
TENSION_LAW = {"kind": "tension_law", "a": 4.0, "b": 2.0, "target_length": 500.0, "inertia": 0.02, "radius": 0.1,
               "stored_length": 5000.0, "min_length": 5.0}

# The "change" column of the error table -> the input(s); one input per message of the row's " / " list.
def _with_force(body: str, table: str):
    """The base scene with a `[body.force]` sub-table of the given TOML lines."""
    return lambda: _toml(_base()) + (f"\n[{body}]\n" if body not in _base() else "") + f"\n[{body}.force]\n{table}\n"


CASES = {
    "`version = 2` at the top": _with(version=2),
    "a `[deployer]` section (the section is `[deployment]`)": _with(deployer={"kind": "uniform"}),
    "`diameter = 0.001` in `[tether]`": _with(tether={"diameter": 0.001}),
    '`theta_deg` with `kind = "nodes"`': _with(initial={**NODES, "theta_deg": 1.0}),
    "`dt0 = 0.1` in `[run]`": _with(run={"dt0": 0.1}),
    '`kind = "x"` in `[tether]`': _with(tether={"kind": "x"}),
    "no `[tether]`": _with(tether=None),
    "no `tether.length`": _with(tether={"length": None}),
    "no `field.kind`": _with(field={"kind": None}),
    '`kind = "kepler"`': _with(field={"kind": "kepler"}),
    '`kind = "free"` without `mass`': _with(platform={"kind": "free"}),
    '`law = "smoothed"` without `T0`': _with(tether={"law": "smoothed"}),
    '`law = "maxwell"`': _with(tether={"law": "maxwell"}),
    "`alpha` with law `hooke`": _with(tether={"alpha": 0.1}),
    "`T0` with law `kelvin_voigt`": _with(tether={"law": "kelvin_voigt", "T0": 1.0}),
    "`length = 0.0`": _with(tether={"length": 0.0}),
    "`density = -1.0`": _with(tether={"density": -1.0}),
    '`eps0 = 0.6` (law `"smoothed"`, `T0 = 1.0`)': _with(tether={"law": "smoothed", "T0": 1.0, "eps0": 0.6}),
    '`EA = "big"` / `EA = true`': [_with(tether={"EA": "big"}), _with(tether={"EA": True})],
    "`EA = inf`": _with(tether={"EA": math.inf}),
    "`theta_deg = 200`": _with(initial={"theta_deg": 200}),
    "`phi_deg = 90`": _with(initial={"phi_deg": 90}),
    '`direction = [0, 1]` (`kind = "straight"`)': _with(initial={"kind": "straight", "direction": [0, 1]}),
    "`direction = [0, 0, 0]`": _with(initial={"kind": "straight", "direction": [0, 0, 0]}),
    "`strain = -1`": _with(initial={"kind": "straight", "direction": [0, 0, 1], "strain": -1}),
    "`velocities` with 1 row, `positions` with 2": _with(initial={**NODES, "velocities": [[0.0, 0.0, 0.0]]}),
    "`positions` with 1 row": _with(initial={**NODES, "positions": [[0.0, 0.0, 1.0]],
                                             "velocities": [[0.0, 0.0, 0.0]]}),
    "both `mean_motion` and `altitude`": _with(field={"mean_motion": 1.1e-3}),
    "`n_saves = 10.0`": _with(run={"n_saves": 10.0}),
    "`n_saves = 1`": _with(run={"n_saves": 1}),
    "`rtol = 2`": _with(run={"rtol": 2}),
    "`accuracy = 0`": _with(run={"accuracy": 0}),
    "`model = 3`": _with(run={"model": 3}),
    "both `t1` and `orbits`": _with(run={"t1": 100.0, "orbits": 1.0}),
    '`orbits` with `kind = "uniform_gravity"`': _with(field={"kind": "uniform_gravity", "altitude": None},
                                                       run={"orbits": 1.0}),
    "`run = 3` at the top": _with(run=3),
    "`name = 3`": _with(name=3),
    '`[deployment]` `kind = "capstan"`': _with(deployment={"kind": "capstan"}),
    "`[deployment]` `kind = 3`": _with(deployment={"kind": 3}),
    '`kind = "uniform"` without `rate`': _with(deployment={**UNIFORM, "rate": None}),
    '`kind = "exponential"` without `final_length`': _with(deployment={**EXPONENTIAL, "final_length": None}),
    '`kind = "profile"` without `duration`': _with(deployment={**PROFILE, "duration": None}),
    '`kind = "tension_law"` without `a`': _with(deployment={**TENSION_LAW, "a": None}),
    '`torque` with `kind = "tension_law"`': _with(deployment={**TENSION_LAW, "torque": 1.0}),
    "`rate = 0.0`": _with(deployment={**UNIFORM, "rate": 0.0}),
    "`kappa = 0`": _with(deployment={**EXPONENTIAL, "kappa": 0}),
    '`rate = "fast"` / `rate = true`': [_with(deployment={**UNIFORM, "rate": "fast"}),
                                        _with(deployment={**UNIFORM, "rate": True})],
    "`final_length = 0.0` / `-5.0`": [_with(deployment={**UNIFORM, "final_length": 0.0}),
                                      _with(deployment={**UNIFORM, "final_length": -5.0})],
    "`duration = 0.0`": _with(deployment={**PROFILE, "duration": 0.0}),
    "`rate = 1.0` without `kind` (kind defaults to `fixed`)": _with(deployment={"rate": 1.0}),
    '`kappa` with `kind = "uniform"`': _with(deployment={**UNIFORM, "kappa": 1e-3}),
    "`coefficients = [[0.1, 0.5]]`": _with(deployment={**PROFILE, "coefficients": [[0.1, 0.5]]}),
    '`coefficients = ["a"]`': _with(deployment={**PROFILE, "coefficients": ["a"]}),
    "`coefficients = [inf]`": _with(deployment={**PROFILE, "coefficients": [math.inf]}),
    "`coefficients = [3.0, 3.0]`, length 100, final_length 50":
        _with(tether={"length": 100.0}, deployment={**PROFILE, "final_length": 50.0, "coefficients": [3.0, 3.0]}),
    "`deployment = 3` at the top": _with(deployment=3),
    "broken TOML (`[run` without `]`, on line 1)": lambda: "[run\n",
    "`force = [1.0, 2.0]` in `[end_body.force]`": _with_force("end_body", 'kind = "constant"\nforce = [1.0, 2.0]'),
    '`kind = "thrust"` in `[end_body.force]`': _with_force("end_body", 'kind = "thrust"'),
    "`limit = 0.0` in `[end_body.force]`":
        _with_force("end_body", 'kind = "constant"\nforce = [1.0, 0.0, 0.0]\nlimit = 0.0'),
    "`times = [1.0, 0.0]` in `[end_body.force]`":
        _with_force("end_body", 'kind = "schedule"\ntimes = [1.0, 0.0]\nforces = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]'),
    "`[platform.force]` on a fixed platform": _with_force("platform", 'kind = "constant"\nforce = [1.0, 0.0, 0.0]'),
    '`[atmosphere]` with `field.kind = "uniform_gravity"`':
        _with(field={"kind": "uniform_gravity", "altitude": None}, atmosphere={"density": 1e-11, "scale_height": 5e4}),
    "`scale_height = 0.0` in `[atmosphere]`": _with(atmosphere={"density": 1e-11, "scale_height": 0.0}),
    "`current = 1.0` in `[tether]` without a `[magnetic_field]`": _with(tether={"current": 1.0}),
    "`eccentricity = 1.0` in `[field]`": _with(field={"eccentricity": 1.0}),
    "`true_anomaly_deg = 10.0` in `[field]` without `eccentricity`": _with(field={"true_anomaly_deg": 10.0}),
    "`inclination_deg = 51.6` in `[field]` without `j2 = true`": _with(field={"inclination_deg": 51.6}),
    "`j2 = \"yes\"` in `[field]`": _with(field={"j2": "yes"}),
    "`semi_major_axis = 6.9e6` and `eccentricity = 0.1` in `[field]` (instead of `altitude`)":
        _with(field={"altitude": None, "semi_major_axis": 6.9e6, "eccentricity": 0.1}),
    "`drag_diameter = -1.0` in `[tether]`": _with(tether={"drag_diameter": -1.0}),
    '`kind = "pulsed"` in `[tether.current]`':
        lambda: _toml({**_base(), "magnetic_field": {}}) + '\n[tether.current]\nkind = "pulsed"\n',
    "`tilt = 5.0` in `[magnetic_field]`": _with(magnetic_field={"tilt": 5.0}),
    '`[magnetic_field]` with `field.kind = "uniform_gravity"`':
        _with(field={"kind": "uniform_gravity", "altitude": None}, magnetic_field={}),
}


def _error_rows() -> list[tuple[str, list[str]]]:
    part = DOC[DOC.index("## Error messages"):]
    part = part[:part.index("\n\n", part.index("| change |"))]
    rows = []
    for line in part.splitlines():
        if not line.startswith("|") or set(line) <= set("|-: "):
            continue
        change, message = _cells(line)[0], "|".join(_cells(line)[1:])
        if change == "change":
            continue
        messages = re.findall(r"`([^`]*)`", message)
        full = []
        for m in messages:
            if m.startswith("… "):  # "… got True": the first message up to its "got", then this tail
                m = full[0][: full[0].rindex("got ")] + m[2:]
            full.append(m)
        rows.append((change, full))
    return rows


ERROR_ROWS = _error_rows()


def test_the_error_table_has_an_input_for_every_row_and_a_row_for_every_input():
    changes = [change for change, _ in ERROR_ROWS]
    assert len(changes) == len(set(changes)), "duplicate rows in the error table"
    assert set(changes) - set(CASES) == set(), "rows of the error table without an input in tests/test_docs.py"
    assert set(CASES) - set(changes) == set(), "inputs in tests/test_docs.py without a row in the error table"


@pytest.mark.parametrize("change,messages", ERROR_ROWS, ids=[c for c, _ in ERROR_ROWS])
def test_every_error_message_is_what_the_parser_raises(change, messages):
    builders = CASES[change] if isinstance(CASES[change], list) else [CASES[change]]
    assert len(builders) == len(messages), f"{change}: {len(messages)} messages, {len(builders)} inputs"
    for build, message in zip(builders, messages):
        data = build()
        text = data if isinstance(data, str) else _toml(data)
        with pytest.raises(ValueError) as info:
            _scene_file.parse_scene(text)
        assert str(info.value) == message, f"{change}:\n{text}"


def test_the_base_scene_is_valid():
    _scene_file.parse_scene(_toml(_base()))
