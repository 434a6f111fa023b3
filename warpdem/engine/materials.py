"""Materials, material pairs and the Hertz-Mindlin coefficients derived from them.

A `Material` holds the bulk properties of one solid (E [Pa], nu [-], density [kg/m3]); a
`MaterialTable` holds the materials and the per-pair collision properties (restitution e,
friction mu), validated here and packed into the device tables of `kernels.types.PairMaterial`.
Effective properties follow LIGGGHTS `model hertz tangential history` (docs/physics.md section 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from warpdem.errors import ConfigError

# [m/s2]: the g of the model's default gravity and of the scenarios
STANDARD_GRAVITY = 9.81
# Allowed ranges, shared with the scenario schema so that both give the same message.
RANGES = {
    "E": (1e5, 1e13, "Pa"),
    "nu": (0.0, 0.5, "-"),
    "density": (1.0, 1e5, "kg/m3"),
    "e": (0.0, 1.0, "-"),
    "mu": (0.0, 10.0, "-"),
}


def check_range(key: str, value, lo: float, hi: float, unit: str, lo_open=False, hi_open=False) -> list[str]:
    """Problems with `value` for `key` (empty list if fine), phrased for the user."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        return [f"{key} = {value!r}: must be a number [{unit}]"]
    if not math.isfinite(x):
        return [f"{key} = {value!r}: must be finite [{unit}]"]
    below = x <= lo if lo_open else x < lo
    above = x >= hi if hi_open else x > hi
    if below or above:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        return [f"{key} = {value!r}: allowed range is {lb}{lo:g}, {hi:g}{rb} {unit}"]
    return []


@dataclass(frozen=True)
class Material:
    """Bulk properties of a solid: Young's modulus E [Pa] (math.inf for a rigid wall), Poisson
    ratio nu [-], density [kg/m3] (None for walls and meshes, whose motion is prescribed)."""

    name: str
    E: float
    nu: float
    density: float | None = None

    def problems(self) -> list[str]:
        p = []
        if self.E != math.inf:  # E = inf: a rigid body (walls, stirrers)
            p += check_range(f"material '{self.name}' E", self.E, *RANGES["E"][:2], RANGES["E"][2])
        p += check_range(f"material '{self.name}' nu", self.nu, RANGES["nu"][0], RANGES["nu"][1], "-", hi_open=True)
        if self.density is not None:
            p += check_range(f"material '{self.name}' density", self.density, *RANGES["density"][:2], "kg/m3")
        return p


def beta_from_restitution(e: float) -> float:
    """beta = ln(e) / sqrt(ln(e)^2 + pi^2) (negative for e < 1, zero for e = 1)."""
    le = math.log(e)
    return le / math.sqrt(le * le + math.pi * math.pi)


def effective_moduli(a: Material, b: Material) -> tuple[float, float]:
    """Y* = 1/[(1-nu_a^2)/E_a + (1-nu_b^2)/E_b], G* = 1/[2(2-nu_a)(1+nu_a)/E_a + 2(2-nu_b)(1+nu_b)/E_b], [Pa]."""
    if a.E == math.inf and b.E == math.inf:
        raise ConfigError([f"pair ({a.name}, {b.name}): two rigid materials cannot be in contact"])
    y = 1.0 / ((1 - a.nu**2) / a.E + (1 - b.nu**2) / b.E)
    g = 1.0 / (2 * (2 - a.nu) * (1 + a.nu) / a.E + 2 * (2 - b.nu) * (1 + b.nu) / b.E)
    return y, g


def hertz_coefficients(y_eff: float, g_eff: float, beta: float, r_eff: float, m_eff: float) -> dict:
    """Overlap-scaled coefficients of the contact law, the quantities of the paper's Table I:
    k_n* = k_n/sqrt(delta) [N m^-3/2], k_t* = k_t/sqrt(delta), gamma_n* = gamma_n/delta^(1/4)
    [kg s^-1 m^-1/4], gamma_t* likewise (LIGGGHTS definitions, docs/physics.md section 2)."""
    root_r = math.sqrt(r_eff)
    kn = 4.0 / 3.0 * y_eff * root_r
    sn = 2.0 * y_eff * root_r
    kt = 8.0 * g_eff * root_r
    c = -2.0 * math.sqrt(5.0 / 6.0) * beta
    return {"kn": kn, "kt": kt, "gamma_n": c * math.sqrt(sn * m_eff), "gamma_t": c * math.sqrt(kt * m_eff)}


def rayleigh_time(radius: float, density: float, E: float, nu: float) -> float:
    """Rayleigh time T_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766) [s], G = E/(2(1+nu))."""
    G = E / (2 * (1 + nu))
    return math.pi * radius * math.sqrt(density / G) / (0.1631 * nu + 0.8766)


def hertz_contact_time(y_eff: float, r_eff: float, m_eff: float, v: float) -> float:
    """Duration of an elastic Hertz impact at approach speed v [m/s]: 2.868 (m*^2/(R* Y*^2 v))^(1/5) [s]."""
    return 2.868 * (m_eff**2 / (r_eff * y_eff**2 * v)) ** 0.2


def hertz_max_overlap(y_eff: float, r_eff: float, m_eff: float, v: float) -> float:
    """Peak overlap of an elastic Hertz impact: (15 m* v^2 / (16 Y* sqrt(R*)))^(2/5) [m]."""
    return (15 * m_eff * v**2 / (16 * y_eff * math.sqrt(r_eff))) ** 0.4


class MaterialTable:
    """Materials by name and the collision properties of each pair.

        mats = MaterialTable()
        glass = mats.add(Material("glass", E=1.5e9, nu=0.45, density=2500.0))
        steel = mats.add(Material("steel", E=2e11, nu=0.3))
        mats.set_pair(glass, glass, e=0.6, mu=0.5)
        mats.set_pair(glass, steel, e=0.6, mu=0.5)

    Every pair that can meet must be set; `check()` names the missing ones.
    """

    def __init__(self):
        self.materials: list[Material] = []
        self._pairs: dict[tuple[int, int], tuple[float, float]] = {}

    def add(self, material: Material) -> int:
        problems = material.problems()
        if problems:
            raise ConfigError(problems)
        if any(m.name == material.name for m in self.materials):
            raise ConfigError([f"material '{material.name}' is defined twice"])
        self.materials.append(material)
        return len(self.materials) - 1

    def replace(self, name_or_id, material: Material) -> int:
        """Put `material` (validated) in place of an existing one, keeping its index and pairs."""
        k = self.index(name_or_id)
        problems = material.problems()
        if problems:
            raise ConfigError(problems)
        if any(m.name == material.name for i, m in enumerate(self.materials) if i != k):
            raise ConfigError([f"material '{material.name}' is defined twice"])
        self.materials[k] = material
        return k

    def index(self, name_or_id) -> int:
        if isinstance(name_or_id, (int, np.integer)):
            if not 0 <= int(name_or_id) < len(self.materials):
                raise ConfigError([f"material id {name_or_id}: allowed range is [0, {len(self.materials) - 1}]"])
            return int(name_or_id)
        for k, m in enumerate(self.materials):
            if m.name == name_or_id:
                return k
        raise ConfigError([f"material {name_or_id!r} is not defined (known: {[m.name for m in self.materials]})"])

    def set_pair(self, a, b, e: float, mu: float):
        """Restitution e in (0, 1] and friction mu in [0, 10] for materials a and b (either order)."""
        ia, ib = self.index(a), self.index(b)
        label = f"pair ({self.materials[ia].name}, {self.materials[ib].name})"
        problems = check_range(f"{label} e", e, 0.0, 1.0, "-", lo_open=True)
        problems += check_range(f"{label} mu", mu, *RANGES["mu"][:2], "-")
        if problems:
            raise ConfigError(problems)
        self._pairs[(min(ia, ib), max(ia, ib))] = (float(e), float(mu))

    def pair(self, a, b) -> tuple[float, float]:
        ia, ib = self.index(a), self.index(b)
        key = (min(ia, ib), max(ia, ib))
        if key not in self._pairs:
            raise ConfigError(
                [f"pair ({self.materials[ia].name}, {self.materials[ib].name}): e and mu are not set; call set_pair"]
            )
        return self._pairs[key]

    def effective(self, a, b) -> dict:
        """Y* [Pa], G* [Pa], beta [-], e [-], mu [-] of a pair."""
        ia, ib = self.index(a), self.index(b)
        e, mu = self.pair(ia, ib)
        y, g = effective_moduli(self.materials[ia], self.materials[ib])
        return {"y_eff": y, "g_eff": g, "beta": beta_from_restitution(e), "e": e, "mu": mu}

    def check(self, used: list[tuple[int, int]]):
        problems = []
        for a, b in used:
            key = (min(a, b), max(a, b))
            if key not in self._pairs:
                problems.append(f"pair ({self.materials[a].name}, {self.materials[b].name}): e and mu are not set; call set_pair")
        if problems:
            raise ConfigError(sorted(set(problems)))

    def tables(self) -> dict[str, np.ndarray]:
        """Flattened [i * n + j] float32 tables; unset pairs get NaN so a use would be caught."""
        n = len(self.materials)
        out = {k: np.full(n * n, np.nan, dtype=np.float32) for k in ("y_eff", "g_eff", "beta", "mu")}
        for i in range(n):
            for j in range(n):
                if (min(i, j), max(i, j)) in self._pairs:
                    eff = self.effective(i, j)
                    for k in out:
                        out[k][i * n + j] = eff[k]
        return out
