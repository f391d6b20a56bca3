"""Random draws of a study: the distributions of ``[random.KEY]`` and the unit-cube designs
(``[sampling]``) behind them; :mod:`gearsweep.study.config.design` applies them to a validated
study.

The draws come from a unit-cube design per grid cell (plain pseudo-random numbers or a
``scipy.stats.qmc`` Sobol, Halton or Latin-hypercube design over the ``replicates`` instances of
the cell), seeded by ``(study seed, cell)`` and mapped through each distribution's quantile
function, so a cell's draws do not depend on any other cell, shard or chunk.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass

import numpy as np
from scipy import stats
from scipy.stats import qmc

from gearsweep.errors import InputError

#: Unit-cube sampling methods ("saltelli": SALib's Saltelli/Sobol design for Sobol indices).
METHODS = ("random", "sobol", "halton", "lhs", "saltelli")
#: Distribution name -> (required parameters, optional parameters).
DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "uniform": (("low", "high"), ()),
    "loguniform": (("low", "high"), ()),
    "normal": (("mean", "std"), ("low", "high")),
    "truncnormal": (("mean", "std", "low", "high"), ()),
    "lognormal": (("median", "sigma"), ("low", "high")),
}
#: Stream number of the random draws (the W-M phases use their own streams in kernels.rng).
DRAW_STREAM = 0x5EED
#: Unit-cube samples are kept inside [EPS, 1 - EPS] so that quantiles stay finite.
EPS = 2.0**-53
#: Truncation intervals with less probability than this are refused.
MIN_MASS = 1e-12


@dataclass(frozen=True)
class Distribution:
    """A univariate distribution with its parameters (see :data:`DISTRIBUTIONS`)."""

    name: str
    params: tuple[tuple[str, float], ...]

    @property
    def p(self) -> dict[str, float]:
        return dict(self.params)

    def to_dict(self) -> dict:
        return {"dist": self.name, **self.p}

    def describe(self) -> str:
        return f"{self.name}(" + ", ".join(f"{k}={v:g}" for k, v in self.params) + ")"

    def _bounds(self) -> tuple[float, float]:
        p = self.p
        return p.get("low", -math.inf), p.get("high", math.inf)

    def support(self) -> tuple[float, float]:
        """Smallest interval holding every value this distribution can produce."""
        lo, hi = self._bounds()
        if self.name == "lognormal":
            lo = max(lo, 0.0)
        return lo, hi

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """Quantile function at unit-cube samples ``u`` (in (0, 1))."""
        p = self.p
        u = np.clip(np.asarray(u, dtype=np.float64), EPS, 1.0 - EPS)
        if self.name == "uniform":
            x = p["low"] + u * (p["high"] - p["low"])
        elif self.name == "loguniform":
            a, b = math.log(p["low"]), math.log(p["high"])
            x = np.exp(a + u * (b - a))
        elif self.name in ("normal", "truncnormal"):
            lo, hi = self._bounds()
            if math.isinf(lo) and math.isinf(hi):
                x = stats.norm.ppf(u, loc=p["mean"], scale=p["std"])
            else:
                a, b = (lo - p["mean"]) / p["std"], (hi - p["mean"]) / p["std"]
                x = stats.truncnorm.ppf(u, a, b, loc=p["mean"], scale=p["std"])
        else:  # lognormal: median * exp(sigma z), optionally truncated to [low, high]
            f_lo, f_hi = self._lognormal_cdf_bounds()
            z = stats.norm.ppf(f_lo + u * (f_hi - f_lo))
            x = p["median"] * np.exp(p["sigma"] * z)
        lo, hi = self._bounds()
        return np.clip(x, lo, hi)

    def _lognormal_cdf_bounds(self) -> tuple[float, float]:
        p = self.p
        lo, hi = self._bounds()

        def cdf(x: float) -> float:
            if x <= 0.0:
                return 0.0
            return float(stats.norm.cdf(math.log(x / p["median"]) / p["sigma"]))

        return cdf(lo), (1.0 if math.isinf(hi) else cdf(hi))

    def mass(self) -> float:
        """Probability of the truncation interval under the untruncated distribution."""
        p = self.p
        lo, hi = self._bounds()
        if self.name in ("normal", "truncnormal"):
            return float(
                stats.norm.cdf((hi - p["mean"]) / p["std"])
                - stats.norm.cdf((lo - p["mean"]) / p["std"])
            )
        if self.name == "lognormal":
            f_lo, f_hi = self._lognormal_cdf_bounds()
            return f_hi - f_lo
        return 1.0


def _number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"parameter '{name}' = {value!r} is not a number")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(f"parameter '{name}' = {value!r} is not finite")
    return v


def make_distribution(spec: dict) -> Distribution:
    """Validate a ``{dist = ..., <parameters>}`` table into a :class:`Distribution`."""
    if "dist" not in spec:
        raise InputError("missing 'dist': one of " + ", ".join(DISTRIBUTIONS))
    name = spec["dist"]
    if name not in DISTRIBUTIONS:
        close = difflib.get_close_matches(str(name), list(DISTRIBUTIONS), n=1, cutoff=0.5)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise InputError(
            f"dist = {name!r} is not a distribution{hint}: allowed " + ", ".join(DISTRIBUTIONS)
        )
    required, optional = DISTRIBUTIONS[name]
    allowed = (*required, *optional)
    for k in spec:
        if k != "dist" and k not in allowed:
            close = difflib.get_close_matches(k, list(allowed), n=1, cutoff=0.5)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise InputError(
                f"unknown parameter '{k}' of {name}{hint}: allowed " + ", ".join(allowed)
            )
    missing = [k for k in required if k not in spec]
    if missing:
        raise InputError(
            f"{name} needs "
            + " and ".join(f"'{k}'" for k in required)
            + f" (missing {', '.join(repr(k) for k in missing)})"
        )
    params = {k: _number(k, spec[k]) for k in allowed if k in spec}
    lo, hi = params.get("low", -math.inf), params.get("high", math.inf)
    if not lo < hi:
        raise InputError(f"low = {lo:g} must be below high = {hi:g}")
    if name == "loguniform" and lo <= 0.0:
        raise InputError(f"loguniform needs 0 < low, got low = {lo:g}")
    for k in ("std", "sigma", "median"):
        if k in params and params[k] <= 0.0:
            raise InputError(f"'{k}' = {params[k]:g} must be > 0")
    dist = Distribution(name, tuple((k, params[k]) for k in allowed if k in params))
    if dist.mass() < MIN_MASS:
        raise InputError(
            f"{dist.describe()}: the interval [low, high] has probability "
            f"{dist.mass():.3g} under the untruncated distribution (allowed >= "
            f"{MIN_MASS:g}): move low / high towards the centre"
        )
    return dist


def _is_prime(p: int) -> bool:
    return p >= 2 and all(p % q for q in range(2, math.isqrt(p) + 1))


def check_design(options: dict, d: int, replicates: int) -> None:
    """Refuse designs that scipy cannot build for ``d`` parameters and ``replicates`` points."""
    method = options["method"]
    if d == 0:
        return
    if method == "sobol":
        if replicates & (replicates - 1):
            lo = 1 << (replicates.bit_length() - 1)
            raise InputError(
                f"method 'sobol' needs a power-of-two number of points per grid cell, but "
                f"replicates = {replicates}: use {lo} or {2 * lo}, or method = 'lhs', 'halton' "
                "or 'random'"
            )
        if d > qmc.Sobol.MAXDIM:
            raise InputError(f"method 'sobol' allows at most {qmc.Sobol.MAXDIM} parameters")
    if method == "saltelli":
        base, rest = divmod(replicates, d + 2)
        if rest or base < 2 or base & (base - 1):
            raise InputError(
                f"method 'saltelli' needs replicates = M x (number of random parameters + 2) "
                f"with M a power of two >= 2 per grid cell (M base samples, first-order and total "
                f"indices): with {d} parameters use {4 * (d + 2)}, {8 * (d + 2)}, "
                f"{16 * (d + 2)}, ... (got replicates = {replicates})"
            )
        if options["optimization"] != "none" or options["strength"] != 1:
            raise InputError("method 'saltelli' takes no strength or optimization")
    if method == "lhs" and options["strength"] == 2:
        p = math.isqrt(replicates)
        if p * p != replicates or not _is_prime(p) or d > p + 1:
            raise InputError(
                f"method 'lhs' with strength = 2 needs replicates = p^2 for a prime p and at "
                f"most p + 1 random parameters (got replicates = {replicates}, {d} parameters)"
            )
    if options["optimization"] != "none" and method == "random":
        raise InputError("optimization applies to the qmc methods only")
    try:
        unit_draws(options, d, replicates, seed=0, cell=0)
    except (ValueError, TypeError) as err:
        raise InputError(f"scipy.stats.qmc cannot build this design: {err}") from None


def _engine(options: dict, d: int, gen: np.random.Generator):
    method = options["method"]
    kw: dict = {"scramble": options["scramble"]}
    if options["optimization"] != "none":
        kw["optimization"] = options["optimization"]
    if method == "lhs":
        kw["strength"] = options["strength"]
    cls = {"sobol": qmc.Sobol, "halton": qmc.Halton, "lhs": qmc.LatinHypercube}[method]
    try:
        return cls(d, rng=gen, **kw)
    except TypeError:  # scipy < 1.15 names the generator ``seed``
        return cls(d, seed=gen, **kw)


#: The qmc-only options with the values a study file means when it leaves them out.
QMC_DEFAULTS = {"scramble": True, "strength": 1, "optimization": "none"}


def as_written(options: dict) -> dict:
    """The ``[sampling]`` table a study file would hold for the resolved ``options``: a
    record fills in every option, and for ``method = 'random'`` (which takes no qmc option)
    the filled-in defaults are left out again, so that the record reads back."""
    if options.get("method", "random") != "random":
        return dict(options)
    return {k: v for k, v in options.items() if QMC_DEFAULTS.get(k, object()) != v}


def growth_refusal(options: dict, d: int) -> str | None:
    """Why a cell's design cannot take more points, or None where it can: for ``random``,
    ``sobol`` and ``halton`` (without ``optimization``) the first n points of a design of
    m > n points are the design of n points, so replicates can be added; a Latin hypercube,
    an optimized design and a Saltelli design are built whole for their size."""
    method = options["method"]
    if d == 0:
        return None
    if method in ("lhs", "saltelli"):
        return (
            f"[sampling] method = '{method}' builds each cell's design whole for its number of "
            "points (more points are a different design), so replicates cannot be added"
        )
    if options.get("optimization", "none") != "none":
        return (
            f"[sampling] optimization = '{options['optimization']}' moves every point of a "
            "cell's design, so replicates cannot be added"
        )
    return None


def unit_draws(options: dict, d: int, replicates: int, *, seed: int, cell: int) -> np.ndarray:
    """Unit-cube design [replicates, d] of one grid cell, a pure function of (seed, cell); for
    the extensible methods (:func:`growth_refusal`) the first n rows do not depend on
    ``replicates`` >= n."""
    gen = np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, DRAW_STREAM, cell])))
    if d == 0:
        return np.zeros((replicates, 0))
    if options["method"] == "random":
        return gen.random((replicates, d))
    if options["method"] == "saltelli":
        return saltelli_unit(d, replicates // (d + 2), seed=int(gen.integers(2**31)))
    if options["method"] == "sobol":  # the next power of two: the same first points, balanced
        m = max(replicates - 1, 1).bit_length()
        u = _engine(options, d, gen).random_base2(m)[:replicates]
        return np.asarray(u, dtype=np.float64)
    return np.asarray(_engine(options, d, gen).random(replicates), dtype=np.float64)


def saltelli_unit(d: int, base: int, *, seed: int) -> np.ndarray:
    """Saltelli design on the unit cube for first-order and total Sobol indices (SALib's
    ``sample.sobol``, scrambled, no second-order rows): [base x (d + 2), d], in blocks of
    d + 2 rows per base sample (A, AB_1 .. AB_d, B), the order ``SALib.analyze.sobol`` needs."""
    from SALib.sample import sobol as salib_sobol

    problem = {"num_vars": d, "names": [f"x{j}" for j in range(d)], "bounds": [[0.0, 1.0]] * d}
    u = salib_sobol.sample(problem, base, calc_second_order=False, scramble=True, seed=seed)
    return np.clip(u, EPS, 1.0 - EPS)
