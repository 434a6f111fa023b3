"""The sweep file: a base scenario and the overrides that make its points.

    base: ../small/tiny.yaml          # a scenario file (relative to this file) or an inline mapping
    name: tiny                        # prefix of the point names (default: this file's name), or a
                                      # template such as "tiny_E{beads.E:g}_s{seed}"
    set:  {stirrer.turns: 0.5}        # overrides applied to every point
    grid:                             # the cartesian product of these lists
      beads.E: [5.0e6, 5.0e7]
      stirrer.depth_over_L: [1, 2]    # alias: stirrer.depth = value x stirrer.length
    zip:                              # lists of one length, varied together (times the grid)
      seed: [1, 2]
      name: [a, b]                    # explicit point names (optional)
    points:                           # extra points, each its own overrides (and optional name)
      - {beads.E: 1.5e8, stirrer.depth: 0.02, name: stiff_deep}
    names: {tiny__beads.E=5e+06__stirrer.depth_over_L=1: soft_shallow}   # renames

A point is the base with its overrides applied (dotted keys into the scenario's sections); its
name is the prefix and its overrides in sorted key order (`tiny__beads.E=5e+06__seed=1`,
sanitised for file names) unless a template, a zip/points `name` or `names` gives one. Every
point is validated as a scenario before anything runs; `SweepError.problems` lists every problem
of every point at once, each prefixed with the point's name.
"""

from __future__ import annotations

import copy
import filecmp
import itertools
import os
import re
import shutil
import sys
from dataclasses import dataclass, field
from types import SimpleNamespace

import yaml
from pydantic import BaseModel

from warpdem.errors import ConfigError
from warpdem.stirring.config import Scenario, ScenarioModel

TOP_KEYS = ("base", "name", "set", "grid", "zip", "points", "names", "description")
# sweep-level aliases: a key that is not a scenario key but sets one
ALIASES = {"stirrer.depth_over_L": ("stirrer.depth", lambda value, data: _round(value * _get(data, "stirrer.length")))}
NAME_KEY = "name"
_SAFE = re.compile(r"[^A-Za-z0-9._=+\-]")
# YAML 1.1 (PyYAML) reads 5e6 and 2.0e-3 as strings: numbers of the sweep and its base are read again
_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")
TEXT_KEYS = ("name", "stl")  # string keys never read as numbers


class SweepError(ConfigError):
    """A sweep file or one of its points is invalid: one line per problem."""


@dataclass
class Point:
    """One run of a sweep: its name, its overrides (dotted key -> value) and its scenario mapping."""

    name: str
    overrides: dict
    data: dict
    problems: list = field(default_factory=list)
    # files the scenario names (its stirrer.stl): path as written in it -> the file it means
    files: dict = field(default_factory=dict)
    # the folder its relative file names are read from (the base scenario's)
    base_dir: str = "."

    def scenario(self) -> Scenario:
        """The point's scenario, validated (ConfigError lists the problems)."""
        return _build_scenario(self.data, self.base_dir)

    def yaml_text(self) -> str:
        return yaml.safe_dump(self.data, sort_keys=False, default_flow_style=None)

    def copy_files(self, out_dir: str) -> bool:
        """Copy the files the scenario names into `out_dir`, where its scenario file is written,
        so that the run reads them from its own folder as it does for a scenario file (and a
        resume finds them there). Only a file whose content differs is rewritten; True when an
        earlier copy was replaced (the point's scenario changed)."""
        replaced = False
        for rel, src in self.files.items():
            dst = os.path.join(out_dir, rel)
            if os.path.abspath(dst) == os.path.abspath(src):
                continue
            if os.path.exists(dst):
                if filecmp.cmp(src, dst, shallow=False):
                    continue
                replaced = True
            os.makedirs(os.path.dirname(os.path.abspath(dst)), exist_ok=True)
            shutil.copyfile(src, dst)
        return replaced

    def paths(self, out_dir: str) -> dict:
        stem = os.path.join(out_dir, self.name)
        return {
            "yaml": stem + ".yaml",
            "output": stem + ".h5",
            "checkpoint": stem + ".h5.ckpt",
            "log": stem + ".log",
        }


@dataclass
class Sweep:
    path: str | None
    prefix: str
    points: list
    stem: str = "sweep"  # the sweep file's name without .sweep.yaml (names its manifest)

    @property
    def names(self) -> list:
        return [p.name for p in self.points]


# ----------------------------------------------------------------------------- validation
def _build_scenario(data: dict, base_dir: str):
    """The scenario of one point (validated by its constructor: ConfigError lists the problems)."""
    return Scenario(data, name=data.get("name"), base_dir=base_dir)


def validate_point(yaml_text: str, base_dir: str = ".") -> list:
    """The problems of one scenario text, one line each (empty: valid)."""
    try:
        data = yaml.safe_load(yaml_text)
    except yaml.YAMLError as exc:
        return [f"not valid YAML: {exc}"]
    if not isinstance(data, dict):
        return [f"scenario: must be a mapping of keys, got {type(data).__name__}"]
    try:
        _build_scenario(data, base_dir)
    except ConfigError as exc:
        return list(getattr(exc, "problems", None) or [str(exc)])
    except Exception as exc:  # noqa: BLE001  (any refusal of the scenario is a problem of the point)
        return [f"{type(exc).__name__}: {exc}"]
    return []


def resolved_point(yaml_text: str, base_dir: str = ".") -> dict:
    """The resolved mapping of a valid scenario text (what the output file stores as `scenario`)."""
    scn = _build_scenario(yaml.safe_load(yaml_text), base_dir)
    return scn.resolved


# ----------------------------------------------------------------------------- dotted keys
def _round(x: float) -> float:
    """Round off float noise (3.9 x 0.03 = 0.11699999999999999 -> 0.117)."""
    return float(f"{x:.12g}")


def _get(data: dict, key: str):
    node = data
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            raise KeyError(key)
        node = node[part]
    return node


def _set(data: dict, key: str, value, known: dict | None) -> str | None:
    """Set a dotted key; a problem (unknown key) or None. `known` is the schema's key tree."""
    parts = key.split(".")
    node, tree = data, known
    for i, part in enumerate(parts[:-1]):
        if tree is not None:
            if part not in tree or not isinstance(tree[part], dict):
                return f"{key}: unknown key {'.'.join(parts[: i + 1])!r}" + _allowed(tree)
            tree = tree[part]
        sub = node.get(part)
        if sub is None:
            sub = node[part] = {}
        elif not isinstance(sub, dict):
            return f"{key}: {'.'.join(parts[: i + 1])} is not a section"
        node = sub
    last = parts[-1]
    if tree is not None and (last not in tree or isinstance(tree[last], dict)):
        return f"{key}: unknown key" + _allowed(tree)
    node[last] = value
    return None


def _allowed(tree: dict) -> str:
    return f" (allowed: {', '.join(tree)})" if tree else ""


def schema_keys() -> dict:
    """The scenario's key tree ({section: {key: None}, key: None})."""

    def tree(model):
        out = {}
        for k, f in model.model_fields.items():
            ann = f.annotation
            out[k] = tree(ann) if isinstance(ann, type) and issubclass(ann, BaseModel) else None
        return out

    return tree(ScenarioModel)


def as_number(v):
    """A string that is a number written the YAML 1.2 way (5e6, 2.0e-3) as a float; else `v`."""
    if isinstance(v, str) and _NUMBER.match(v.strip()):
        return float(v)
    return v


def _numbers(data):
    if isinstance(data, dict):
        return {k: v if k in TEXT_KEYS else _numbers(v) for k, v in data.items()}
    if isinstance(data, list):
        return [_numbers(v) for v in data]
    return as_number(data)


# ----------------------------------------------------------------------------- names
def format_value(v) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        s = f"{v:g}"
        return s if float(s) == v else repr(v)
    return str(v)


def sanitise(name: str) -> str:
    return _SAFE.sub("-", str(name)).strip(".") or "point"


def auto_name(prefix: str, overrides: dict) -> str:
    parts = [prefix] + [f"{k}={format_value(v)}" for k, v in sorted(overrides.items())]
    return sanitise("__".join(parts))


def _namespace(overrides: dict) -> SimpleNamespace:
    root: dict = {}
    for k, v in overrides.items():
        node = root
        parts = k.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = v

    def ns(d):
        return SimpleNamespace(**{k: ns(v) if isinstance(v, dict) else v for k, v in d.items()})

    return ns(root)


# ----------------------------------------------------------------------------- expansion
def load(path: str) -> dict:
    try:
        with open(path) as fh:
            spec = yaml.safe_load(fh)
    except FileNotFoundError:
        raise SweepError([f"sweep file {path!r} does not exist"]) from None
    except yaml.YAMLError as exc:
        raise SweepError([f"{path}: not valid YAML: {exc}"]) from None
    return spec


def _base(spec: dict, sweep_dir: str, problems: list) -> tuple[dict, str]:
    base = spec.get("base")
    if isinstance(base, dict):
        return copy.deepcopy(base), sweep_dir
    if isinstance(base, str):
        path = base if os.path.isabs(base) else os.path.join(sweep_dir, base)
        try:
            with open(path) as fh:
                data = yaml.safe_load(fh) or {}
        except FileNotFoundError:
            problems.append(f"base: scenario file {path!r} does not exist")
            return {}, sweep_dir
        except yaml.YAMLError as exc:
            problems.append(f"base: {path}: not valid YAML: {exc}")
            return {}, sweep_dir
        if not isinstance(data, dict):
            problems.append(f"base: {path}: must be a mapping of keys")
            return {}, sweep_dir
        return data, os.path.dirname(os.path.abspath(path))
    problems.append("base: required: a scenario file (path relative to the sweep file) or a mapping")
    return {}, sweep_dir


def _mapping(spec: dict, key: str, problems: list) -> dict:
    v = spec.get(key)
    if v is None:
        return {}
    if not isinstance(v, dict):
        problems.append(f"{key}: must be a mapping of dotted keys, got {type(v).__name__}")
        return {}
    return {str(k): x for k, x in v.items()}


def _lists(spec: dict, key: str, problems: list) -> dict:
    out = {}
    for k, v in _mapping(spec, key, problems).items():
        if not isinstance(v, list) or not v:
            problems.append(f"{key}.{k}: must be a non-empty list of values")
        else:
            out[k] = v
    return out


def _combinations(spec: dict, problems: list) -> list:
    """The override mappings of the points, in order: grid x zip, then the explicit points."""
    grid = _lists(spec, "grid", problems)
    zipped = _lists(spec, "zip", problems)
    if NAME_KEY in grid:
        problems.append("grid.name: names cannot be a grid (use zip, points or names)")
        grid.pop(NAME_KEY)
    lengths = {k: len(v) for k, v in zipped.items()}
    if len(set(lengths.values())) > 1:
        problems.append("zip: the lists must have one length, got " + ", ".join(f"{k}: {n}" for k, n in lengths.items()))
        zipped = {}
    for k in set(grid) & set(zipped):
        problems.append(f"{k}: both in grid and zip")
    rows = [dict(zip(zipped, vals)) for vals in zip(*zipped.values())] if zipped else [{}]
    combos = []
    if grid or zipped or spec.get("points") is None:
        for vals in itertools.product(*grid.values()):
            for row in rows:
                combos.append(dict(dict(zip(grid, vals)), **row))
    points = spec.get("points")
    if points is not None:
        if not isinstance(points, list):
            problems.append(f"points: must be a list of mappings, got {type(points).__name__}")
        else:
            for i, p in enumerate(points):
                if not isinstance(p, dict):
                    problems.append(f"points[{i}]: must be a mapping of dotted keys, got {type(p).__name__}")
                else:
                    combos.append({str(k): v for k, v in p.items()})
    return [{k: v if k == NAME_KEY else _numbers(v) for k, v in c.items()} for c in combos]


def _files(data: dict, base_dir: str) -> dict:
    """The mesh a point's scenario names, relative to the base scenario's folder (where it is
    validated); the point's copy of it goes beside the point's scenario file (Point.copy_files)."""
    st = data.get("stirrer")
    stl = st.get("stl") if isinstance(st, dict) else None
    if not isinstance(stl, str) or os.path.isabs(stl):
        return {}  # an absolute path is refused by the point's validation
    return {stl: os.path.normpath(os.path.join(base_dir, stl))}


def expand(spec: dict, sweep_path: str | None = None, validate: bool = True) -> Sweep:
    """The points of a sweep mapping (`sweep_path`: where relative paths start). Raises SweepError
    with every problem of the file and of its points (each point's prefixed with its name)."""
    problems: list[str] = []
    if not isinstance(spec, dict):
        raise SweepError([f"sweep: must be a mapping of keys, got {type(spec).__name__}"])
    for k in spec:
        if k not in TOP_KEYS:
            problems.append(f"{k}: unknown key (allowed: {', '.join(TOP_KEYS)})")
    sweep_dir = os.path.dirname(os.path.abspath(sweep_path)) if sweep_path else os.getcwd()
    base, base_dir = _base(spec, sweep_dir, problems)
    stem = os.path.basename(sweep_path or "sweep")
    for ext in (".yaml", ".yml", ".sweep"):
        stem = stem[: -len(ext)] if stem.endswith(ext) else stem
    template = spec.get("name", stem)
    if not isinstance(template, str):
        problems.append(f"name: must be a string (prefix or template), got {type(template).__name__}")
        template = stem
    base = _numbers(base)
    common = {k: _numbers(v) for k, v in _mapping(spec, "set", problems).items()}
    renames = _mapping(spec, "names", problems)
    combos = _combinations(spec, problems)
    known = schema_keys()
    # an unknown key is one problem of the sweep, not one per point
    bad_keys = set()
    for key in dict.fromkeys(list(common) + [k for c in combos for k in c if k != NAME_KEY]):
        p = _set({}, ALIASES[key][0] if key in ALIASES else key, None, known)
        if p:
            problems.append(p if key not in ALIASES else f"{key}: sets {p}")
            bad_keys.add(key)
    points: list[Point] = []
    for combo in combos:
        explicit = combo.pop(NAME_KEY, None)
        overrides = dict(combo)
        if "{" in template:
            try:
                name = template.format_map(vars(_namespace(overrides)))
            except (KeyError, AttributeError, ValueError, IndexError) as exc:
                problems.append(f"name: template {template!r} cannot be filled for {overrides}: {exc}")
                name = auto_name(stem, overrides)
        else:
            name = auto_name(template, overrides)
        name = sanitise(renames.pop(name, name) if explicit is None else explicit)
        data = copy.deepcopy(base)
        point_problems = []
        for key, value in dict(common, **overrides).items():
            if key in bad_keys:
                continue
            target = key
            if key in ALIASES:
                target, conv = ALIASES[key]
                try:
                    value = conv(value, data)
                except (KeyError, TypeError) as exc:
                    point_problems.append(f"{key} = {value!r}: cannot be converted ({type(exc).__name__}: {exc})")
                    continue
            p = _set(data, target, value, known)
            if p:
                point_problems.append(p)
        data["name"] = name
        points.append(Point(name, overrides, data, point_problems, _files(data, base_dir), base_dir))
    for old in renames:
        problems.append(f"names: {old!r} is not the name of any point (names: {', '.join(p.name for p in points)})")
    seen: dict[str, int] = {}
    for p in points:
        seen[p.name] = seen.get(p.name, 0) + 1
    for n, c in seen.items():
        if c > 1:
            problems.append(f"{n}: {c} points have this name (give names: or a template)")
    if validate:  # a point with an unknown key is validated without it: every problem at once
        for p in points:
            p.problems += [m for m in validate_point(p.yaml_text(), base_dir) if m not in p.problems]
    for p in points:
        problems += [f"{p.name}: {msg}" for msg in p.problems]
    if not points and not problems:
        problems.append("sweep: no points (grid, zip and points are all empty)")
    if problems:
        raise SweepError(problems)
    return Sweep(sweep_path, stem if "{" in template else template, points, stem)


def load_sweep(path: str, validate: bool = True) -> Sweep:
    """Read, expand and validate a sweep file (raises SweepError listing every problem)."""
    return expand(load(path), path, validate=validate)


if __name__ == "__main__":  # for shell scripts: python -m warpdem.sweep.spec FILE prints its points' names
    print(" ".join(load_sweep(sys.argv[1], validate=False).names))
