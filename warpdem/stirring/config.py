"""Scenario files: the schema of the stirring experiment, its validation and its resolution.

A scenario is a YAML mapping (see docs/scenarios.md for every key, unit, default and range):

    beads:     {d: 2.0e-3, E: 5.0e6}
    container: {diameter: 0.04, height: 0.06}
    stirrer:   {length: 0.016, diameter: 0.0027, depth: 0.02, rate: 1.0, turns: 2}

`Scenario.from_yaml(path)` validates everything before any simulation and raises one
`ConfigError` with one line per problem (key, value, what is allowed); `scenario.resolved`
is the full mapping with defaults filled in and derived values (dt, bead count) computed.
"""

from __future__ import annotations

import copy
import json
import math
import os
from dataclasses import dataclass

from warpdem.errors import ConfigError
from warpdem.engine.materials import Material, RANGES, beta_from_restitution, rayleigh_time

REQUIRED = object()


@dataclass(frozen=True)
class Key:
    """One scenario key: type, default (REQUIRED if none), allowed range, unit, meaning."""

    kind: type | tuple
    default: object = REQUIRED
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    unit: str = "-"
    doc: str = ""
    nullable: bool = False


def _material(d_default):
    """Material keys; beads need all, walls and cylinder default to the beads' values."""
    same = "same as beads" if d_default else REQUIRED
    return {
        "E": Key(float, same if d_default else REQUIRED, RANGES["E"][0], RANGES["E"][1], unit="Pa", doc="Young's modulus"),
        "nu": Key(float, same if d_default else 0.45, 0.0, 0.5, hi_open=True, doc="Poisson ratio"),
        "e": Key(float, same if d_default else 0.6, 0.0, 1.0, lo_open=True, doc="restitution coefficient (with the beads)"),
        "mu": Key(float, same if d_default else 0.5, 0.0, 10.0, doc="friction coefficient (with the beads; 0 = frictionless)"),
    }


SCHEMA = {
    "name": Key(str, None, nullable=True, doc="run name (default: the file name)"),
    "seed": Key(int, 0, 0, 2**31 - 1, doc="random seed of the bead insertion"),
    "beads": {
        "d": Key(float, REQUIRED, 0.0, 1.0, lo_open=True, unit="m", doc="bead diameter"),
        "density": Key(float, 2500.0, RANGES["density"][0], RANGES["density"][1], unit="kg/m3", doc="grain density rho_g"),
        **_material(False),
    },
    "walls": _material(True),
    "cylinder": _material(True),
    "container": {
        "diameter": Key(float, REQUIRED, 0.0, 100.0, lo_open=True, unit="m", doc="inner diameter of the vertical cylindrical container"),
        "height": Key(float, REQUIRED, 0.0, 1000.0, lo_open=True, unit="m", doc="height of the packing after pouring to the top (target free surface)"),
    },
    "stirrer": {
        "length": Key(float, REQUIRED, 0.0, 100.0, lo_open=True, unit="m", doc="cylinder length L"),
        "diameter": Key(float, REQUIRED, 0.0, 100.0, lo_open=True, unit="m", doc="cylinder diameter D"),
        "facets": Key(int, 32, 3, 4096, doc="facets around the perimeter (32 x 12 gives 832 triangles)"),
        "segments": Key(int, 12, 1, 4096, doc="segments along the axis"),
        "stl": Key(str, None, nullable=True, doc="mesh file (STL/OBJ) instead of the generated cylinder, path relative to the scenario file; axis along x, centred on the origin"),
        "stl_scale": Key(float, 1.0, 0.0, 1e6, lo_open=True, doc="factor from the file's units to metres"),
        "depth": Key(float, REQUIRED, 0.0, 1000.0, lo_open=True, unit="m", doc="depth h of the axis below the target free surface"),
        "rate": Key(float, 0.5, 0.0, 100.0, lo_open=True, unit="turn/s", doc="rotation rate about the vertical axis"),
        "turns": Key(float, 20.0, 0.0, 1e4, lo_open=True, unit="turn", doc="number of turns"),
    },
    "time_step": {
        "dt": Key(float, None, 0.0, 1.0, lo_open=True, unit="s", nullable=True, doc="time step; default rayleigh_fraction x T_R"),
        "rayleigh_fraction": Key(float, 0.15, 0.0, 0.3, lo_open=True, doc="dt as a fraction of the Rayleigh time T_R when dt is not given"),
    },
    "fill": {
        "packing_fraction": Key(float, 0.60, 0.3, 0.74, doc="expected packing fraction, sets the bead count"),
        "count": Key(int, None, 1, 10**9, nullable=True, doc="bead count (default from the packing fraction)"),
        "lattice_spacing": Key(float, 1.2, 1.05, 3.0, unit="d", doc="spacing of the insertion lattice"),
        "jitter": Key(float, 0.02, 0.0, 0.02, unit="d", doc="random displacement of inserted beads (keeps spacing - 2 jitter > 1)"),
        "mu_during_pour": Key(float, None, 0.0, 10.0, nullable=True, doc="bead-bead friction while pouring (stages 1-3; e.g. 0 for a dense bed), restored before settling (default: beads.mu)"),
        "side_wall_mu_during_fill": Key(float, None, 0.0, 10.0, nullable=True,
                                        doc="bead friction of the container's side wall while pouring, settling and stiffening (the floor keeps walls.mu); "
                                            "then the side wall gets walls.mu and the bed settles again (stage settle_wall): 0 avoids the reversed "
                                            "wall friction a pour or a soft fill leaves (docs/scenarios.md) (default: walls.mu throughout)"),
        "E_during_fill": Key(float, None, RANGES["E"][0], RANGES["E"][1], unit="Pa", nullable=True,
                             doc="softer beads for stages 1-4 (all moduli scaled by E_during_fill / beads.E, dt by the square root of its inverse), "
                                 "then the stiffen stage restores E with gravity raised by the same factor, an exact static equivalent, and lowers it to g; "
                                 "this reverses the side-wall friction (docs/scenarios.md, stage 5): for timing and stationary states"),
        "stiffen_time": Key(float, None, 0.0, 1e3, lo_open=True, unit="s", nullable=True,
                            doc="duration of the gravity ramp of the stiffen stage (default 10 sound-crossing times of the bed, estimated from the bottom pressure)"),
    },
    "settle": {
        "ke_per_bead": Key(float, None, 0.0, 1.0, lo_open=True, unit="J", nullable=True, doc="settled when the mean kinetic energy per bead falls below this (default 1e-6 m g d)"),
        "max_time": Key(float, 3.0, 0.0, 1e3, lo_open=True, unit="s", doc="longest simulated time of one settling stage"),
    },
    "output": {
        "timeseries_every": Key(int, 100, 1, 10**9, unit="steps", doc="one time-series row every this many steps"),
        "snapshot_every_turns": Key(float, 0.5, 0.0, 1e4, unit="turn", doc="snapshot interval in turns (0: none)"),
        "stationary_turns": Key(float, None, 0.0, 1e4, lo_open=True, unit="turn", nullable=True, doc="the stationary drag averages the last this many turns (default: half the turns, at most 5)"),
        "checkpoint_every_seconds": Key(float, 300.0, 0.0, 1e6, lo_open=True, unit="s (wall clock)", doc="checkpoint interval"),
        "checkpoint_every_steps": Key(int, None, 1, 10**12, nullable=True, unit="steps", doc="also checkpoint every this many steps (reproducible tests)"),
        "vtk": Key(bool, False, doc="write ParaView .vtp files (particles, stirrer) with each snapshot"),
        "progress_every_seconds": Key(float, 5.0, 0.0, 1e6, lo_open=True, unit="s", doc="log line interval when not on a terminal"),
    },
    "engine": {
        "skin": Key(float, None, 0.0, 1.0, lo_open=True, unit="m", nullable=True, doc="Verlet skin (default 0.2 d)"),
        "max_neighbors": Key(int, 32, 1, 1024, doc="neighbour slots per bead"),
        "max_mesh_candidates": Key(int, 64, 1, 4096, doc="triangles remembered per bead near the stirrer"),
        "max_mesh_contacts": Key(int, 6, 1, 64, doc="stirrer contact history slots per bead"),
        "max_overlap_fraction": Key(float, 0.1, 0.0, 0.5, lo_open=True, doc="stop when an overlap exceeds this fraction of d"),
        "check_every": Key(int, 100, 1, 10**6, unit="steps", doc="steps per captured graph between host checks"),
        "pair_once": Key(bool, None, nullable=True, doc="each bead pair evaluated once, by its lower-id bead (SimulationConfig.pair_once; max_neighbors <= 64; default: on on the CPU, off on CUDA)"),
        "pair_slots": Key(bool, None, nullable=True, doc="one thread per neighbour slot for the particle contacts (SimulationConfig.pair_slots; default: off)"),
    },
}

DT_STABILITY_LIMIT = 0.3  # dt above 0.3 T_R is refused (LIGGGHTS practice: 0.1-0.2 T_R)


def _type_name(kind):
    return {float: "a number", int: "an integer", str: "a string", bool: "true or false"}.get(kind, str(kind))


def _check(path: str, value, key: Key) -> tuple[object, list[str]]:
    if value is None:
        if key.nullable:
            return None, []
        return None, [f"{path} = null: must be {_type_name(key.kind)}"]
    if key.kind is bool:
        if not isinstance(value, bool):
            return value, [f"{path} = {value!r}: must be true or false"]
        return value, []
    if key.kind is str:
        if not isinstance(value, str):
            return value, [f"{path} = {value!r}: must be a string"]
        return value, []
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return value, [f"{path} = {value!r}: must be {_type_name(key.kind)}" + (f" [{key.unit}]" if key.unit != "-" else "")]
    if key.kind is int and (float(value) != int(value)):
        return value, [f"{path} = {value!r}: must be an integer"]
    v = int(value) if key.kind is int else float(value)
    if isinstance(v, float) and not math.isfinite(v):
        return v, [f"{path} = {value!r}: must be finite"]
    lo_bad = key.lo is not None and (v <= key.lo if key.lo_open else v < key.lo)
    hi_bad = key.hi is not None and (v >= key.hi if key.hi_open else v > key.hi)
    if lo_bad or hi_bad:
        lb = "(" if key.lo_open else "["
        rb = ")" if key.hi_open else "]"
        return v, [f"{path} = {value!r}: allowed range is {lb}{key.lo:g}, {key.hi:g}{rb} {key.unit}".rstrip()]
    return v, []


def _validate(data, schema, prefix, problems) -> dict:
    out = {}
    if not isinstance(data, dict):
        problems.append(f"{prefix or 'scenario'}: must be a mapping of keys, got {type(data).__name__}")
        data = {}
    for k in data:
        if k not in schema:
            problems.append(f"{prefix}{k}: unknown key (allowed: {', '.join(schema)})")
    for k, spec in schema.items():
        path = f"{prefix}{k}"
        if isinstance(spec, dict):
            out[k] = _validate(data.get(k, {}) if data.get(k) is not None else {}, spec, path + ".", problems)
            continue
        if k not in data:
            if spec.default is REQUIRED:
                problems.append(f"{path}: required [{spec.unit}] ({spec.doc})")
                out[k] = None
            else:
                out[k] = copy.deepcopy(spec.default)
            continue
        out[k], p = _check(path, data[k], spec)
        problems.extend(p)
    return out


def _loader():
    """PyYAML's SafeLoader, reading 5e6 and 2.0e-3 as numbers as YAML 1.2 does (YAML 1.1
    needs a dot and a sign in the exponent, so 5.0e6 would otherwise be a string)."""
    import re  # noqa: PLC0415

    import yaml  # noqa: PLC0415

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)$|^[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?$|"
                   r"^[-+]?[0-9][0-9_]*\.[0-9_]*$|^[-+]?\.(?:inf|Inf|INF)$|^\.(?:nan|NaN|NAN)$"),
        list("-+0123456789."),
    )
    return Loader


class Scenario:
    """A validated, resolved stirring scenario. SI units throughout."""

    def __init__(self, data: dict, name: str | None = None, base_dir: str = "."):
        problems: list[str] = []
        r = _validate(data, SCHEMA, "", problems)
        if problems:
            raise ConfigError(problems)
        for mat in ("walls", "cylinder"):
            for k, v in r[mat].items():
                if v == "same as beads":
                    r[mat][k] = r["beads"][k]
        r["name"] = r["name"] or name or "scenario"
        self.base_dir = base_dir
        self._derive(r, problems)
        if problems:
            raise ConfigError(problems)
        self.resolved = r

    @classmethod
    def from_yaml(cls, path: str) -> "Scenario":
        import yaml  # noqa: PLC0415  (pyyaml: only the scenario layer needs it)

        try:
            with open(path) as fh:
                data = yaml.load(fh, Loader=_loader())
        except FileNotFoundError:
            raise ConfigError([f"scenario file {path!r} does not exist"]) from None
        except yaml.YAMLError as exc:
            raise ConfigError([f"{path}: not valid YAML: {exc}"]) from None
        stem = os.path.splitext(os.path.basename(path))[0]
        return cls(data if data is not None else {}, name=stem, base_dir=os.path.dirname(os.path.abspath(path)))

    @classmethod
    def from_text(cls, text: str) -> "Scenario":
        """From the resolved JSON stored in an output file."""
        data = json.loads(text)
        derived = data.pop("derived", None)
        base = data.pop("base_dir", ".")
        s = cls(data, base_dir=base)
        if derived is not None:
            s.resolved["derived"] = derived
        return s

    def to_text(self) -> str:
        d = copy.deepcopy(self.resolved)
        d["base_dir"] = self.base_dir
        return json.dumps(d, indent=1, sort_keys=True)

    def user_keys(self) -> dict:
        """The resolved mapping without the derived block (what a scenario file may contain)."""
        d = copy.deepcopy(self.resolved)
        d.pop("derived", None)
        return d

    def _derive(self, r, problems):
        b, c, st = r["beads"], r["container"], r["stirrer"]
        d = b["d"]
        radius = 0.5 * d
        t_r = rayleigh_time(radius, b["density"], b["E"], b["nu"])
        # the stiffest contact sets the limit: walls or cylinder may be stiffer than the beads
        for mat in ("walls", "cylinder"):
            t_r = min(t_r, rayleigh_time(radius, b["density"], r[mat]["E"], r[mat]["nu"]))
        dt = r["time_step"]["dt"]
        if dt is None:
            dt = r["time_step"]["rayleigh_fraction"] * t_r
        elif dt > DT_STABILITY_LIMIT * t_r:
            problems.append(f"time_step.dt = {dt!r}: above the stability limit {DT_STABILITY_LIMIT} T_R = {DT_STABILITY_LIMIT * t_r:.3g} s "
                            f"(Rayleigh time T_R = {t_r:.3g} s); use dt <= {DT_STABILITY_LIMIT * t_r:.3g} or rayleigh_fraction")
        R_c = 0.5 * c["diameter"]
        L, D, h, H = st["length"], st["diameter"], st["depth"], c["height"]
        if c["diameter"] < 4 * d:
            problems.append(f"container.diameter = {c['diameter']!r}: must be at least 4 bead diameters ({4 * d:g} m)")
        half_diag = math.hypot(0.5 * L, 0.5 * D)
        if half_diag > R_c - d:
            problems.append(f"stirrer.length = {L!r}: the turning cylinder (half-diagonal {half_diag:.4g} m) must clear the container wall "
                            f"(radius {R_c:g} m) by one bead diameter")
        if D < d:
            problems.append(f"stirrer.diameter = {D!r}: must be at least the bead diameter {d:g} m")
        z_axis = H - h
        if z_axis - 0.5 * D < 2 * d:
            problems.append(f"stirrer.depth = {h!r}: the cylinder bottom must be at least 2 d above the floor (axis at {z_axis:.4g} m, "
                            f"container.height {H:g} m); allowed range is (0, {H - 0.5 * D - 2 * d:.4g}] m")
        if h < 0.5 * D + d:
            problems.append(f"stirrer.depth = {h!r}: the cylinder must be covered by at least one bead diameter; minimum {0.5 * D + d:.4g} m")
        fill = r["fill"]
        v_bead = math.pi * d**3 / 6
        v_cyl = math.pi * (0.5 * D) ** 2 * L
        count = fill["count"] or int(round(fill["packing_fraction"] * (math.pi * R_c**2 * H - v_cyl) / v_bead))
        below = int(round(fill["packing_fraction"] * math.pi * R_c**2 * max(z_axis - 0.5 * D - d, 0.0) / v_bead))
        if st["stl"] is not None:
            path = os.path.join(self.base_dir, st["stl"])
            if not os.path.exists(path):
                problems.append(f"stirrer.stl = {st['stl']!r}: file not found (looked for {path})")
        m = b["density"] * v_bead
        ke = r["settle"]["ke_per_bead"] or 1e-6 * m * 9.81 * d
        turns = st["turns"]
        stationary = r["output"]["stationary_turns"] or min(5.0, 0.5 * turns)
        if stationary > turns:
            problems.append(f"output.stationary_turns = {stationary!r}: cannot exceed stirrer.turns = {turns!r}")
        e_fill = fill["E_during_fill"]
        if e_fill is not None and e_fill > b["E"]:
            problems.append(f"fill.E_during_fill = {e_fill!r}: must not exceed beads.E = {b['E']!r} Pa (it softens the fill)")
        soft = (e_fill / b["E"]) if e_fill is not None else 1.0
        r["derived"] = {
            "dt": dt, "fill_stiffness_factor": soft, "dt_fill": dt / math.sqrt(soft), "rayleigh_time": t_r, "container_radius": R_c, "axis_height": z_axis, "bead_count": count,
            "beads_below_cylinder": min(below, count), "bead_mass": m, "settle_ke_per_bead": ke, "omega": 2 * math.pi * st["rate"],
            "stationary_turns": stationary, "E_star": b["E"] / (b["density"] * 9.81 * d), "beta": beta_from_restitution(b["e"]),
            "drag_scale_grain": b["density"] * 9.81 * L**2 * D,
        }

    def materials(self):
        """(MaterialTable, bead, side wall, cylinder, floor) for this scenario; the side wall and the
        floor both have the `walls` keys."""
        from warpdem.engine.materials import MaterialTable  # noqa: PLC0415

        r = self.resolved
        mats = MaterialTable()
        bead = mats.add(Material("beads", r["beads"]["E"], r["beads"]["nu"], r["beads"]["density"]))
        wall = mats.add(Material("walls", r["walls"]["E"], r["walls"]["nu"]))
        cyl = mats.add(Material("cylinder", r["cylinder"]["E"], r["cylinder"]["nu"]))
        mats.set_pair(bead, bead, e=r["beads"]["e"], mu=r["beads"]["mu"])
        mats.set_pair(bead, wall, e=r["walls"]["e"], mu=r["walls"]["mu"])
        mats.set_pair(bead, cyl, e=r["cylinder"]["e"], mu=r["cylinder"]["mu"])
        # the floor: the walls' material under its own index, so the fill can make the side wall
        # frictionless while the floor keeps its friction (fill.side_wall_mu_during_fill)
        floor = mats.add(Material("floor", r["walls"]["E"], r["walls"]["nu"]))
        mats.set_pair(bead, floor, e=r["walls"]["e"], mu=r["walls"]["mu"])
        return mats, bead, wall, cyl, floor

    def run(self, output: str, device=None, resume: bool = False, log=None, max_wall: float | None = None):
        """Run all stages, writing `output` (HDF5); see warpdem.runner.run_scenario."""
        from warpdem.stirring.runner import run_scenario  # noqa: PLC0415

        return run_scenario(self, output, device=device, resume=resume, log=log, max_wall=max_wall)


def schema_markdown() -> str:
    """The schema as a Markdown table (docs/scenarios.md is generated from this)."""
    lines = ["| key | type | default | allowed | unit | meaning |", "|---|---|---|---|---|---|"]

    def walk(schema, prefix):
        for k, spec in schema.items():
            if isinstance(spec, dict):
                walk(spec, prefix + k + ".")
                continue
            default = "required" if spec.default is REQUIRED else ("null" if spec.default is None else repr(spec.default))
            if spec.lo is not None:
                allowed = f"{'(' if spec.lo_open else '['}{spec.lo:g}, {spec.hi:g}{')' if spec.hi_open else ']'}"
            else:
                allowed = ""
            lines.append(f"| `{prefix}{k}` | {_type_name(spec.kind)}{' or null' if spec.nullable else ''} | {default} | {allowed} | {spec.unit} | {spec.doc} |")

    walk(SCHEMA, "")
    return "\n".join(lines)
