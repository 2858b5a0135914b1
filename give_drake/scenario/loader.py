"""Loading scenario files: a structural check of the raw YAML, then the typed load.

``load_scenario`` checks the YAML against the schema (``give_drake.scenario.config``)
first, so a bad file gives one line naming the file, the field and the value
(``ScenarioError``), and the CLI turns that into exit code 2.
"""

# No `from __future__ import annotations`: the checks read real field types.
import dataclasses as dc
import json
import math
from pathlib import Path

import yaml

from give_drake.common.backends import check_backend_name
from give_drake.common.types import FRUITS
from give_drake.perception.config import BACKEND_FACTORIES as PERCEPTION_BACKENDS
from give_drake.policy.config import POLICY_BACKENDS
from give_drake.prompt.config import SIP_BACKEND_FACTORIES
from give_drake.prompt.config import validate_config as validate_vgp_config
from give_drake.common.types import FRUIT_FOOTPRINT_RADIUS
from give_drake.scenario.config import ObjectPlacement, Scenario, ScenarioError
from give_drake.scenario.participants import scenario_participant
from give_drake.scenario.schema import check_scenario_data, resolve_field_types

def check_backends(s: Scenario) -> None:
    """Every backend name is one the project knows (caught before anything starts)."""
    for table, name, field in ((PERCEPTION_BACKENDS, s.perception.backend, "perception.backend"),
                               (SIP_BACKEND_FACTORIES, s.prompt.backend, "prompt.backend"),
                               # "none": a station without policy and control
                               ({**POLICY_BACKENDS, "none": ""}, s.policy.backend,
                                "policy.backend")):
        try:
            check_backend_name(table, name, field)
        except ValueError as e:
            raise ScenarioError(str(e)) from None


def check_no_overlap(s: Scenario) -> None:
    """No two fruits' footprints (circles covering them in the table plane) overlap."""
    placed = [(i, p.name, s.object_xy(p)) for i, p in enumerate(s.objects)]
    for k, (i, a, pa) in enumerate(placed):
        for j, b, pb in placed[k + 1:]:
            gap = math.dist(pa, pb) - FRUIT_FOOTPRINT_RADIUS[a] - FRUIT_FOOTPRINT_RADIUS[b]
            if gap < 0:
                raise ScenarioError(f"field 'objects[{j}]': {b} at ({pb[0]:.3f}, {pb[1]:.3f}) "
                                    f"overlaps {a} (objects[{i}]) by {-gap * 100:.1f} cm")


def check_semantics(s: Scenario) -> None:
    """Cross-field checks: names exist, positions lie on the table, times > 0."""
    check_backends(s)
    if s.setting not in (1, 2):
        raise ScenarioError(f"field 'setting' must be 1 or 2, got {s.setting}")
    try:                        # the YAML loader sets fields after __post_init__ ran on defaults
        validate_vgp_config(s.vgp)
    except ValueError as e:
        raise ScenarioError(f"field 'vgp': {e}") from None
    openpi_error = s.policy.openpi.validation_error()
    if s.policy.backend == "openpi" and openpi_error:
        raise ScenarioError(f"field 'policy.openpi.{openpi_error}")
    for key, xy in s.locations.items():
        if len(xy) != 2:
            raise ScenarioError(f"field 'locations.{key}' must be [x, y], got {xy}")
    names = [p.name for p in s.objects]
    for i, p in enumerate(s.objects):
        if p.name not in FRUITS:
            raise ScenarioError(f"field 'objects[{i}].name': unknown object '{p.name}' "
                                f"(known: {', '.join(FRUITS)})")
        if p.xy and len(p.xy) != 2:
            raise ScenarioError(f"field 'objects[{i}].xy' must be [x, y], got {p.xy}")
        if not p.xy and p.location not in s.locations:
            raise ScenarioError(f"field 'objects[{i}].location': unknown location "
                                f"'{p.location}' (known: {', '.join(s.locations)})")
        x, y = s.object_xy(p)
        (cx, cy), (sx, sy) = s.table.center_xy, s.table.size_xy
        margin = 0.03 - 1e-9     # a point computed on the margin line is on the table
        if not (abs(x - cx) <= sx / 2 - margin and abs(y - cy) <= sy / 2 - margin):
            raise ScenarioError(f"field 'objects[{i}]': {p.name} at ({x:.3f}, {y:.3f}) "
                                "is outside the table")
    if len(set(names)) != len(names):
        raise ScenarioError(f"field 'objects': each fruit may appear once, got {names}")
    check_no_overlap(s)
    if s.target not in names:
        raise ScenarioError(f"field 'target': '{s.target}' is not among the objects {names}")
    for field in ("time_step", "duration", "control_period"):
        value = getattr(s, field)
        if not (math.isfinite(value) and value > 0):     # overrides skip the YAML check
            raise ScenarioError(f"field '{field}' must be a positive finite number, got {value}")
    for cam_name in ("head_camera", "wrist_camera"):
        cam = getattr(s, cam_name)
        if cam.width <= 0 or cam.height <= 0 or cam.rate_hz <= 0:
            raise ScenarioError(f"field '{cam_name}': width, height and rate_hz must be positive")
    size = s.policy.image_size_hw
    if len(size) != 2 or not all(isinstance(n, int) and n > 0 for n in size):
        raise ScenarioError(f"field 'policy.image_size_hw' must be [height, width] > 0, got {size}")
    try:
        s.plant.validate()
    except ValueError as e:
        raise ScenarioError(f"field 'plant': {e}") from None
    try:
        s.human_actor.far_hand = s.human_actor.far_hand or s.human.far_hand
        s.human_actor.validate()
    except ValueError as e:
        raise ScenarioError(f"field 'human_actor': {e}") from None
    for field in ("pointing_hand_position", "handover_palm_position"):
        if len(getattr(s.human, field)) != 3:
            raise ScenarioError(f"field 'human.{field}' must be [x, y, z]")
    scenario_participant(s)


# --- `--set section.field=value` overrides --------------------------------------

def parse_setting(setting: str) -> tuple[list, object]:
    """``"policy.backend=grounded"`` -> (["policy", "backend"], "grounded").

    The value is read as YAML (``3`` an integer, ``0.5`` a number, ``true`` a
    boolean, ``[1, 2]`` a list, anything else a string); a path step that is an
    integer indexes a list (``objects.0.name=mango``)."""
    key, sep, raw = setting.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ScenarioError(f"--set '{setting}': expected section.field=value")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    path = [int(p) if p.isdigit() else p for p in key.split(".")]
    return path, value


def _set_in(data, path: list, value, setting: str) -> None:
    node = data
    for i, step in enumerate(path):
        where = ".".join(str(p) for p in path[:i + 1])
        last = i == len(path) - 1
        if isinstance(step, int):
            if not isinstance(node, list) or not 0 <= step < len(node):
                raise ScenarioError(f"--set '{setting}': no list item '{where}'")
        elif not isinstance(node, dict):
            raise ScenarioError(f"--set '{setting}': field '{where}' is not a section")
        elif step not in node and not (last and i > 0 and _is_free_mapping(node)):
            raise ScenarioError(f"--set '{setting}': unknown field '{where}'")
        if last:
            node[step] = value
        else:
            node = node[step]


def _is_free_mapping(node: dict) -> bool:
    """A dict-typed field (e.g. ``locations``) whose keys are the user's."""
    return all(isinstance(v, list) for v in node.values())


def apply_settings(scenario: Scenario, settings) -> Scenario:
    """A new Scenario with each ``section.field=value`` of ``settings`` applied,
    checked exactly like a scenario file (``check_scenario_data``, the typed load,
    ``check_semantics``); errors are one-line ScenarioErrors naming the field."""
    from pydrake.common.yaml import yaml_load_typed

    if not settings:
        return scenario
    data = json.loads(json.dumps(dc.asdict(scenario)))
    for setting in settings:
        path, value = parse_setting(setting)
        _set_in(data, path, value, setting)
        try:
            check_scenario_data(data)
        except ScenarioError as e:
            raise ScenarioError(f"--set '{setting}': {e}") from None
    resolve_field_types(Scenario)
    try:
        updated = yaml_load_typed(schema=Scenario, data=yaml.safe_dump(data))
    except (RuntimeError, ValueError) as e:
        raise ScenarioError(f"--set: {str(e).splitlines()[0]}") from None
    check_semantics(updated)
    return updated


def load_scenario(path, overrides=None, settings=None) -> "Scenario":
    """Load and check a scenario file; errors are ScenarioError naming the file.
    ``overrides``: top-level field -> value; ``settings``: ``--set`` strings
    (``section.field=value``, see ``apply_settings``), applied after them."""
    from pydrake.common.yaml import yaml_load_typed   # Drake's bindings: only when loading

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read scenario file ({e.strerror})") from None
    try:
        data = yaml.safe_load(text)
        resolve_field_types(Scenario)
        check_scenario_data(data)
        scenario = yaml_load_typed(schema=Scenario, data=text) if data else Scenario()
        for key, value in (overrides or {}).items():
            setattr(scenario, key, value)
        check_semantics(scenario)
        scenario = apply_settings(scenario, settings)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{path}: not valid YAML ({str(e).splitlines()[0]})") from None
    except ScenarioError as e:
        raise ScenarioError(f"{path}: {e}") from None
    except (RuntimeError, ValueError) as e:
        raise ScenarioError(f"{path}: {str(e).splitlines()[0]}") from None
    return scenario
