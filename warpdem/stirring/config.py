"""The stirring scenario: a typed, validated model of the experiment, and what follows from it.

A scenario is a YAML mapping (docs/scenarios.md lists every key, unit, default and range):

    beads:     {d: 2.0e-3, E: 5.0e6}
    container: {diameter: 0.04, height: 0.06}
    stirrer:   {length: 0.016, diameter: 0.0027, depth: 0.02, rate: 1.0, turns: 2}

`Scenario.from_yaml(path)` validates everything before any simulation and raises one
`ConfigError` with one line per problem (key, value, what is allowed). `scenario.config` is the
typed model (`scenario.config.beads.d`), `scenario.derived` the values computed from it (dt,
bead count, ...), and `scenario.resolved` the same as one plain mapping (what output files store).
"""

from __future__ import annotations

import json
import math
import os
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, Strict, ValidationError, model_validator
from pydantic.fields import FieldInfo
from pydantic_core import PydanticCustomError

from warpdem.engine import STANDARD_GRAVITY
from warpdem.engine.config import MAX_MESH_CANDIDATES
from warpdem.engine.materials import RANGES, Material, MaterialTable, beta_from_restitution, rayleigh_time
from warpdem.errors import ConfigError
from warpdem.stirring import rain
from warpdem.stirring.mesh_checks import stl_problems

DT_STABILITY_LIMIT = 0.3  # dt above 0.3 T_R is refused (LIGGGHTS practice: 0.1-0.2 T_R)
SAME_AS_BEADS = "same as beads"
# keys older files store that the schema no longer has (the engine's switchable pair walks)
REMOVED_KEYS = {"engine": ("pair_once", "pair_slots", "pair_two_pass")}
MAX_FILE_BYTES = 1 << 20  # a scenario file is a few hundred bytes: a larger one is refused unread
SHOWN_CHARS = 80  # a value echoed in a message is cut to this many characters


def _number(v):
    """A real number; YAML 1.1 loaders read 5e6 and 2.0e-3 as strings, which are parsed here."""
    if isinstance(v, bool):
        raise PydanticCustomError("float_type", "must be a number")
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            raise PydanticCustomError("float_parsing", "must be a number") from None
    return v


def _integer(v):
    """An integer; a float with an integral value (32.0) is accepted."""
    if isinstance(v, bool) or isinstance(v, str):
        raise PydanticCustomError("int_type", "must be an integer")
    if isinstance(v, float) and v.is_integer():
        return int(v)
    return v


Num = Annotated[float, BeforeValidator(_number), Field(allow_inf_nan=False)]
Int = Annotated[int, BeforeValidator(_integer)]
Bool = Annotated[bool, Strict()]
Str = Annotated[str, Strict()]


def num(default: Any = ..., lo=None, hi=None, *, lo_open=False, hi_open=False, unit="-", doc="", shown=None) -> Any:
    """A field with its allowed range [lo, hi] (open ends with lo_open / hi_open), unit and meaning."""
    bounds = {("gt" if lo_open else "ge"): lo, ("lt" if hi_open else "le"): hi}
    extra = {"unit": unit, "lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open}
    if shown is not None:
        extra["default_shown"] = shown
    return Field(default, description=doc, json_schema_extra=extra, **{k: v for k, v in bounds.items() if v is not None})


def text(default: Any = None, doc="") -> Any:
    return Field(default, description=doc, json_schema_extra={"unit": "-"})


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_default=False)


E_RANGE = dict(lo=RANGES["E"][0], hi=RANGES["E"][1], unit="Pa")
NU = dict(lo=0.0, hi=0.5, hi_open=True, doc="Poisson ratio")
E_PAIR = dict(lo=0.0, hi=1.0, lo_open=True, doc="restitution coefficient (with the beads)")
MU_PAIR = dict(lo=0.0, hi=10.0, doc="friction coefficient (with the beads; 0 = frictionless)")


class Beads(_Section):
    d: Num = num(..., 0.0, 1.0, lo_open=True, unit="m", doc="bead diameter")
    density: Num = num(2500.0, RANGES["density"][0], RANGES["density"][1], unit="kg/m3", doc="grain density rho_g")
    E: Num = num(..., **E_RANGE, doc="Young's modulus")
    nu: Num = num(0.45, **NU)
    e: Num = num(0.6, **E_PAIR)
    mu: Num = num(0.5, **MU_PAIR)


class WallMaterial(_Section):
    """A material that defaults to the beads' values (null: the same as beads)."""

    E: Num | None = num(None, **E_RANGE, doc="Young's modulus", shown=SAME_AS_BEADS)
    nu: Num | None = num(None, **NU, shown=SAME_AS_BEADS)
    e: Num | None = num(None, **E_PAIR, shown=SAME_AS_BEADS)
    mu: Num | None = num(None, **MU_PAIR, shown=SAME_AS_BEADS)

    def filled(self, beads: Beads) -> "WallMaterial":
        return WallMaterial(**{k: getattr(beads, k) if v is None else v for k, v in self.model_dump().items()})


class Container(_Section):
    diameter: Num = num(..., 0.0, 100.0, lo_open=True, unit="m", doc="inner diameter of the vertical cylindrical container")
    height: Num = num(
        ..., 0.0, 1000.0, lo_open=True, unit="m", doc="height of the packing after pouring to the top (target free surface)"
    )


class Stirrer(_Section):
    length: Num = num(..., 0.0, 100.0, lo_open=True, unit="m", doc="cylinder length L")
    diameter: Num = num(..., 0.0, 100.0, lo_open=True, unit="m", doc="cylinder diameter D")
    facets: Int = num(32, 3, 4096, doc="facets around the perimeter (32 x 12 gives 832 triangles)")
    segments: Int = num(12, 1, 4096, doc="segments along the axis")
    stl: Str | None = text(
        None,
        doc="mesh file (STL/OBJ), a closed surface, instead of the generated cylinder: path relative to the scenario file, "
        "in its folder; axis along x, centred on the origin; checked before the run (Mesh stirrers, docs/scenarios.md)",
    )
    stl_scale: Num = num(1.0, 0.0, 1e6, lo_open=True, doc="factor from the file's unit to metres (0.001 for millimetres)")
    depth: Num = num(..., 0.0, 1000.0, lo_open=True, unit="m", doc="depth h of the axis below the target free surface")
    rate: Num = num(0.5, 0.0, 100.0, lo_open=True, unit="turn/s", doc="rotation rate about the vertical axis")
    turns: Num = num(20.0, 0.0, 1e4, lo_open=True, unit="turn", doc="number of turns")


class TimeStep(_Section):
    dt: Num | None = num(None, 0.0, 1.0, lo_open=True, unit="s", doc="time step; default rayleigh_fraction x T_R")
    rayleigh_fraction: Num = num(
        0.15, 0.0, 0.3, lo_open=True, doc="dt as a fraction of the Rayleigh time T_R when dt is not given"
    )


class Fill(_Section):
    packing_fraction: Num = num(0.60, 0.3, 0.74, doc="expected packing fraction, sets the bead count")
    count: Int | None = num(None, 1, 10**9, doc="bead count (default from the packing fraction)")
    lattice_spacing: Num = num(1.2, 1.05, 3.0, unit="d", doc="spacing of the insertion lattice")
    jitter: Num = num(0.02, 0.0, 0.02, unit="d", doc="random displacement of inserted beads (keeps spacing - 2 jitter > 1)")
    method: Str = text("lattice", doc="lattice (each pour at once, from the lattice) or rain (beads inserted during the run)")
    rain_rate: Num | None = num(None, 0.0, 1e9, lo_open=True, unit="beads/s", doc="rain: insertion rate (required for rain)")
    rain_velocity: Num = num(0.0, 0.0, 100.0, unit="m/s", doc="rain: downward speed of the inserted beads")
    rain_clearance: Num = num(5.0, 1.0, 1e4, unit="d", doc="rain: lowest centres of the slab above container.height")
    rain_slab_thickness: Num | None = num(None, 0.0, 1e4, unit="d", doc="rain: height range of the centres (default: auto)")
    mu_during_pour: Num | None = num(
        None,
        0.0,
        10.0,
        doc="bead-bead friction while pouring (stages 1-3; e.g. 0 for a dense bed), restored before settling (default: beads.mu)",
    )
    side_wall_mu_during_fill: Num | None = num(
        None,
        0.0,
        10.0,
        doc="bead friction of the container's side wall while pouring, settling and stiffening (the floor keeps walls.mu); "
        "then the side wall gets walls.mu and the bed settles again (stage settle_wall): 0 avoids the reversed "
        "wall friction a pour or a soft fill leaves (docs/scenarios.md) (default: walls.mu throughout)",
    )
    E_during_fill: Num | None = num(
        None,
        **E_RANGE,
        doc="softer beads for stages 1-4 (all moduli scaled by E_during_fill / beads.E, dt by the square root of its inverse), "
        "then the stiffen stage restores E with gravity raised by the same factor, an exact static equivalent, and lowers it "
        "to g; this reverses the side-wall friction (docs/scenarios.md, stage 5): for timing and stationary states",
    )
    stiffen_time: Num | None = num(
        None,
        0.0,
        1e3,
        lo_open=True,
        unit="s",
        doc="duration of the gravity ramp of the stiffen stage (default 10 sound-crossing times of the bed, "
        "estimated from the bottom pressure)",
    )


class Settle(_Section):
    ke_per_bead: Num | None = num(
        None,
        0.0,
        1.0,
        lo_open=True,
        unit="J",
        doc="settled when the mean kinetic energy per bead falls below this (default 1e-6 m g d)",
    )
    max_time: Num = num(3.0, 0.0, 1e3, lo_open=True, unit="s", doc="longest simulated time of one settling stage")


class Output(_Section):
    timeseries_every: Int = num(
        100, 1, 10**9, unit="steps", doc="one time-series row every this many steps (a multiple of engine.check_every, or less)"
    )
    snapshot_every_turns: Num = num(0.5, 0.0, 1e4, unit="turn", doc="snapshot interval in turns (0: none)")
    stationary_turns: Num | None = num(
        None,
        0.0,
        1e4,
        lo_open=True,
        unit="turn",
        doc="the stationary drag averages the last this many turns (default: half the turns, at most 5)",
    )
    checkpoint_every_seconds: Num = num(300.0, 0.0, 1e6, lo_open=True, unit="s (wall clock)", doc="checkpoint interval")
    checkpoint_every_steps: Int | None = num(
        None, 1, 10**12, unit="steps", doc="also checkpoint every this many steps (reproducible tests)"
    )
    vtk: Bool = Field(
        False, description="write ParaView .vtp files (particles, stirrer) with each snapshot", json_schema_extra={"unit": "-"}
    )
    progress_every_seconds: Num = num(5.0, 0.0, 1e6, lo_open=True, unit="s", doc="log line interval when not on a terminal")


class Engine(_Section):
    skin: Num | None = num(None, 0.0, 1.0, lo_open=True, unit="m", doc="Verlet skin (default 0.2 d)")
    max_neighbors: Int = num(32, 1, 1024, doc="neighbour slots per bead")
    max_mesh_candidates: Int = num(64, 1, MAX_MESH_CANDIDATES, doc="triangles remembered per bead near the stirrer")
    max_mesh_contacts: Int = num(6, 1, 64, doc="stirrer contact history slots per bead")
    max_overlap_fraction: Num = num(0.1, 0.0, 0.5, lo_open=True, doc="stop when an overlap exceeds this fraction of d")
    check_every: Int = num(100, 1, 10**6, unit="steps", doc="steps per captured graph between host checks")


class ScenarioModel(BaseModel):
    """The keys of a scenario file."""

    model_config = ConfigDict(extra="forbid", validate_default=False)

    name: Str | None = text(None, doc="run name (default: the file name)")
    seed: Int = num(0, 0, 2**31 - 1, doc="random seed of the bead insertion")
    beads: Beads
    walls: WallMaterial
    cylinder: WallMaterial
    container: Container
    stirrer: Stirrer
    time_step: TimeStep
    fill: Fill
    settle: Settle
    output: Output
    engine: Engine

    @model_validator(mode="before")
    @classmethod
    def _sections_default_to_empty(cls, data):
        """A missing or null section is an empty one, so each of its required keys is reported."""
        if isinstance(data, dict):
            data = dict(data)
            for k, f in cls.model_fields.items():
                if isinstance(f.annotation, type) and issubclass(f.annotation, BaseModel) and data.get(k) is None:
                    data[k] = {}
        return data


class Derived(BaseModel):
    """Values that follow from the scenario keys (SI)."""

    model_config = ConfigDict(extra="ignore")

    dt: float = Field(description="time step [s]")
    fill_stiffness_factor: float = Field(description="E_during_fill / beads.E (1 without a soft fill)")
    dt_fill: float = Field(description="time step of the fill stages [s]")
    rayleigh_time: float = Field(description="Rayleigh time of the stiffest contact [s]")
    container_radius: float = Field(description="[m]")
    axis_height: float = Field(description="height of the stirrer axis above the floor [m]")
    bead_count: int = Field(description="beads to insert")
    beads_below_cylinder: int = Field(description="beads of the first pour")
    bead_mass: float = Field(description="[kg]")
    settle_ke_per_bead: float = Field(description="settling threshold [J]")
    omega: float = Field(description="stirrer angular velocity [rad/s]")
    stationary_turns: float = Field(description="[turn]")
    rotation_steps: int = Field(
        description="steps of the rotation stage: stirrer.turns / stirrer.rate / dt, rounded to whole time-series rows"
    )
    E_star: float = Field(description="E / (rho_g g d)")
    beta: float = Field(description="damping ratio of the restitution coefficient")
    drag_scale_grain: float = Field(description="rho_g g L^2 D [N]")


# ---------------------------------------------------------------------------- error messages
_TYPE_NAMES = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}


def _field_at(loc: tuple) -> tuple[FieldInfo | None, list[str]]:
    """The FieldInfo at a validation-error location and the keys allowed beside it."""
    model, info = ScenarioModel, None
    for part in loc:
        if model is None or part not in model.model_fields:
            return None, list(model.model_fields) if model is not None else []
        info = model.model_fields[part]
        model = info.annotation if isinstance(info.annotation, type) and issubclass(info.annotation, BaseModel) else None
    return info, []


def _show(v) -> str:
    text = "null" if v is None else repr(v)
    return text if len(text) <= SHOWN_CHARS else text[: SHOWN_CHARS - 3] + "..."


def _range(extra: dict) -> str:
    lb, rb = ("(" if extra["lo_open"] else "["), (")" if extra["hi_open"] else "]")
    return f"{lb}{_fmt(extra['lo'])}, {_fmt(extra['hi'])}{rb}"


def _fmt(x) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


def _problem(err: dict) -> str:
    loc = tuple(str(p) for p in err["loc"] if not isinstance(p, int))
    path = ".".join(loc) or "scenario"
    kind, value = err["type"], err.get("input")
    if kind == "extra_forbidden":
        if len(loc) == 2 and loc[1] in REMOVED_KEYS.get(loc[0], ()):
            return f"{path}: no longer a key (the particle-force walk is chosen by the device); delete it"
        _, allowed = _field_at(loc[:-1] + ("\0",))
        return f"{path}: unknown key (allowed: {', '.join(allowed)})"
    info, _ = _field_at(loc)
    extra = (info.json_schema_extra or {}) if info is not None else {}
    unit = extra.get("unit", "-")
    if kind == "missing":
        return f"{path}: required [{unit}] ({info.description if info else ''})"
    if kind in ("model_type", "dict_type", "model_attributes_type"):
        return f"{path}: must be a mapping of keys, got {type(value).__name__}"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal") and "lo" in extra:
        return f"{path} = {_show(value)}: allowed range is {_range(extra)} {unit}".rstrip()
    if kind in ("float_type", "float_parsing"):
        return f"{path} = {_show(value)}: must be a number" + (f" [{unit}]" if unit != "-" else "")
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return f"{path} = {_show(value)}: must be an integer"
    if kind in ("bool_type", "bool_parsing"):
        return f"{path} = {_show(value)}: must be true or false"
    if kind == "string_type":
        return f"{path} = {_show(value)}: must be a string"
    if kind == "finite_number":
        return f"{path} = {_show(value)}: must be finite"
    return f"{path} = {_show(value)}: {err['msg']}"


def _problems(exc: ValidationError) -> list[str]:
    out = []
    for err in exc.errors():
        p = _problem(err)
        if p not in out:  # an optional number reports its type problem once, not once per branch
            out.append(p)
    return out


# ---------------------------------------------------------------------------- the file
def load_yaml(path: str):
    """The YAML mapping of a scenario file, or ConfigError saying why the file cannot be one."""
    import yaml  # noqa: PLC0415  (pyyaml: only reading a scenario file needs it)

    class Loader(yaml.SafeLoader):
        """SafeLoader without aliases (an alias bomb expands a small file into gigabytes) and
        refusing duplicate keys (the second value would win silently)."""

        def compose_node(self, parent, index):
            if self.check_event(yaml.AliasEvent):
                mark = self.peek_event().start_mark
                raise yaml.composer.ComposerError(None, None, "aliases (*name) are not allowed in a scenario file", mark)
            return super().compose_node(parent, index)

        def construct_mapping(self, node, deep=False):
            seen = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                if isinstance(key, (str, int, float, bool)) and key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {str(key)[:SHOWN_CHARS]!r}", key_node.start_mark
                    )
                seen.add(key)
            return super().construct_mapping(node, deep=deep)

    if os.path.isdir(path):
        raise ConfigError([f"scenario {path!r} is a directory, not a YAML file"])
    try:
        size = os.path.getsize(path)
        if size > MAX_FILE_BYTES:
            raise ConfigError([f"scenario file {path!r}: {size} bytes, more than the {MAX_FILE_BYTES} a scenario may have"])
        with open(path, encoding="utf-8") as fh:
            return yaml.load(fh, Loader=Loader)  # noqa: S506  (a SafeLoader)
    except FileNotFoundError:
        raise ConfigError([f"scenario file {path!r} does not exist"]) from None
    except UnicodeDecodeError as exc:
        raise ConfigError([f"scenario file {path!r}: not UTF-8 text (byte {exc.start}); save it as UTF-8 YAML"]) from None
    except OSError as exc:
        raise ConfigError([f"scenario file {path!r}: cannot be read ({exc.strerror or exc})"]) from None
    except yaml.YAMLError as exc:
        msg = str(exc)
        raise ConfigError([f"{path}: not valid YAML: {msg[:400]}"]) from None


# ---------------------------------------------------------------------------- the scenario
class Scenario:
    """A validated stirring scenario with its derived values. SI units throughout.

    `config` is the typed model (walls and cylinder filled in from the beads), `derived` the
    computed values, `resolved` both as one plain mapping."""

    def __init__(self, data: dict, name: str | None = None, base_dir: str = "."):
        if not isinstance(data, dict):
            raise ConfigError([f"scenario: must be a mapping of keys, got {type(data).__name__}"])
        try:
            cfg = ScenarioModel.model_validate(data)
        except ValidationError as exc:
            raise ConfigError(_problems(exc)) from None
        cfg.walls = cfg.walls.filled(cfg.beads)
        cfg.cylinder = cfg.cylinder.filled(cfg.beads)
        cfg.name = cfg.name or name or "scenario"
        self.config = cfg
        self.base_dir = base_dir
        self.path: str | None = None  # the scenario file, when read from one
        problems: list[str] = []
        self.derived = self._derive(problems)
        if problems:
            raise ConfigError(problems)

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def resolved(self) -> dict:
        """The resolved keys and the derived values (`resolved["derived"]`) as plain mappings."""
        return dict(self.config.model_dump(), derived=self.derived.model_dump())

    @classmethod
    def from_yaml(cls, path: str) -> "Scenario":
        """The scenario of a YAML file (UTF-8, at most MAX_FILE_BYTES, no aliases, no duplicate keys)."""
        data = load_yaml(path)
        stem = os.path.splitext(os.path.basename(path))[0]
        s = cls(data if data is not None else {}, name=stem, base_dir=os.path.dirname(os.path.abspath(path)))
        s.path = path
        return s

    @classmethod
    def from_text(cls, text: str) -> "Scenario":
        """From the resolved JSON stored in an output file (the stored derived values are kept).
        Keys the schema no longer has (written by an older warpdem) are left out."""
        data = json.loads(text)
        stored = data.pop("derived", None)
        base = data.pop("base_dir", ".")
        data = {k: v for k, v in data.items() if k in ScenarioModel.model_fields}
        for k, v in data.items():
            section = ScenarioModel.model_fields[k].annotation
            if isinstance(v, dict) and isinstance(section, type) and issubclass(section, BaseModel):
                data[k] = {key: x for key, x in v.items() if key in section.model_fields}
        s = cls(data, base_dir=base)
        if stored is not None:
            s.derived = Derived(**dict(s.derived.model_dump(), **stored))
        return s

    def to_text(self) -> str:
        return json.dumps(dict(self.resolved, base_dir=self.base_dir), indent=1, sort_keys=True)

    def user_keys(self) -> dict:
        """The resolved mapping without the derived block (what a scenario file may contain)."""
        return self.config.model_dump()

    def _derive(self, problems: list[str]) -> Derived:
        c = self.config
        b, cont, st, fill = c.beads, c.container, c.stirrer, c.fill
        d = b.d
        radius = 0.5 * d
        t_r = rayleigh_time(radius, b.density, b.E, b.nu)
        # the stiffest contact sets the limit: walls or cylinder may be stiffer than the beads
        for mat in (c.walls, c.cylinder):
            t_r = min(t_r, rayleigh_time(radius, b.density, mat.E, mat.nu))
        dt = c.time_step.dt
        limit = DT_STABILITY_LIMIT * t_r
        if dt is None:
            dt = c.time_step.rayleigh_fraction * t_r
        elif dt > limit:
            problems.append(
                f"time_step.dt = {dt!r}: above the stability limit {DT_STABILITY_LIMIT} T_R = {limit:.3g} s "
                f"(Rayleigh time T_R = {t_r:.3g} s); use dt <= {limit:.3g} or rayleigh_fraction"
            )
        R_c = 0.5 * cont.diameter
        L, D, h, H = st.length, st.diameter, st.depth, cont.height
        if cont.diameter < 4 * d:
            problems.append(f"container.diameter = {cont.diameter!r}: must be at least 4 bead diameters ({4 * d:g} m)")
        half_diag = math.hypot(0.5 * L, 0.5 * D)
        if half_diag > R_c - d:
            problems.append(
                f"stirrer.length = {L!r}: the turning cylinder (half-diagonal {half_diag:.4g} m) must clear the container "
                f"wall (radius {R_c:g} m) by one bead diameter"
            )
        if D < d:
            problems.append(f"stirrer.diameter = {D!r}: must be at least the bead diameter {d:g} m")
        z_axis = H - h
        deepest = H - 0.5 * D - 2 * d
        if z_axis - 0.5 * D < 2 * d and deepest > 0:
            problems.append(
                f"stirrer.depth = {h!r}: the cylinder bottom must be at least 2 d above the floor (axis at {z_axis:.4g} m, "
                f"container.height {H:g} m); allowed range is (0, {deepest:.4g}] m"
            )
        elif z_axis - 0.5 * D < 2 * d:
            problems.append(
                f"container.height = {H!r}: too low for the stirrer, no stirrer.depth fits; it must exceed "
                f"stirrer.diameter / 2 + 2 beads.d = {0.5 * D + 2 * d:.4g} m"
            )
        if h < 0.5 * D + d:
            problems.append(
                f"stirrer.depth = {h!r}: the cylinder must be covered by at least one bead diameter; minimum {0.5 * D + d:.4g} m"
            )
        v_bead = math.pi * d**3 / 6
        v_cyl = math.pi * (0.5 * D) ** 2 * L
        count = fill.count or int(round(fill.packing_fraction * (math.pi * R_c**2 * H - v_cyl) / v_bead))
        below = int(round(fill.packing_fraction * math.pi * R_c**2 * max(z_axis - 0.5 * D - d, 0.0) / v_bead))
        if st.stl is not None:
            path = os.path.join(self.base_dir, st.stl)
            inside = os.path.normpath(os.path.join(os.path.abspath(self.base_dir), st.stl))
            if os.path.isabs(st.stl) or os.path.commonpath([inside, os.path.abspath(self.base_dir)]) != os.path.abspath(
                self.base_dir
            ):
                problems.append(
                    f"stirrer.stl = {_show(st.stl)}: must lie in the scenario's folder ({self.base_dir}); copy the mesh "
                    "there, or link it there (a symbolic link in the folder is followed)"
                )
            elif not os.path.exists(path):
                problems.append(f"stirrer.stl = {st.stl!r}: file not found (looked for {path})")
            else:
                problems += stl_problems(st, self.base_dir, R_c, H, z_axis, d)
        problems += rain.problems(fill, d, R_c, H, dt)
        every, check = c.output.timeseries_every, c.engine.check_every
        if every > check and every % check:  # rows are written between the blocks of check_every steps
            problems.append(
                f"output.timeseries_every = {every}: must be a multiple of engine.check_every = {check}, or less than it"
            )
        m = b.density * v_bead
        g = STANDARD_GRAVITY
        stationary = c.output.stationary_turns or min(5.0, 0.5 * st.turns)
        if stationary > st.turns:
            problems.append(f"output.stationary_turns = {stationary!r}: cannot exceed stirrer.turns = {st.turns!r}")
        e_fill = fill.E_during_fill
        if e_fill is not None and e_fill > b.E:
            problems.append(f"fill.E_during_fill = {e_fill!r}: must not exceed beads.E = {b.E!r} Pa (it softens the fill)")
        soft = (e_fill / b.E) if e_fill is not None else 1.0
        return Derived(
            dt=dt,
            fill_stiffness_factor=soft,
            dt_fill=dt / math.sqrt(soft),
            rayleigh_time=t_r,
            container_radius=R_c,
            axis_height=z_axis,
            bead_count=count,
            beads_below_cylinder=min(below, count),
            bead_mass=m,
            settle_ke_per_bead=c.settle.ke_per_bead or 1e-6 * m * g * d,
            omega=2 * math.pi * st.rate,
            stationary_turns=stationary,
            rotation_steps=int(round(st.turns / st.rate / dt / every)) * every,
            E_star=b.E / (b.density * g * d),
            beta=beta_from_restitution(b.e),
            drag_scale_grain=b.density * g * L**2 * D,
        )

    def materials(self):
        """(MaterialTable, bead, side wall, cylinder, floor) for this scenario; the side wall and the
        floor both have the `walls` keys."""
        c = self.config
        mats = MaterialTable()
        bead = mats.add(Material("beads", c.beads.E, c.beads.nu, c.beads.density))
        wall = mats.add(Material("walls", c.walls.E, c.walls.nu))
        cyl = mats.add(Material("cylinder", c.cylinder.E, c.cylinder.nu))
        mats.set_pair(bead, bead, e=c.beads.e, mu=c.beads.mu)
        mats.set_pair(bead, wall, e=c.walls.e, mu=c.walls.mu)
        mats.set_pair(bead, cyl, e=c.cylinder.e, mu=c.cylinder.mu)
        # the floor: the walls' material under its own index, so the fill can make the side wall
        # frictionless while the floor keeps its friction (fill.side_wall_mu_during_fill)
        floor = mats.add(Material("floor", c.walls.E, c.walls.nu))
        mats.set_pair(bead, floor, e=c.walls.e, mu=c.walls.mu)
        return mats, bead, wall, cyl, floor
