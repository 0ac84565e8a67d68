"""hevopt: energy management of hybrid-electric vehicles.

Every standard strategy (OOL rule, ECMS, A-ECMS, PMP, DP, convex) on
validated quasi-static vehicle models, the DP optimum in well under a second,
from Python. The numbers are the Rust library's (the same as the ``hevopt``
command line's); this package converts them to NumPy arrays, dicts and
pandas frames.

>>> import hevopt
>>> r = hevopt.run("p2", "udds", "dp")
>>> r.fuel_g, r.trajectory["soc"].shape  # doctest: +SKIP
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, Iterable, List, Mapping, Optional, Union

import numpy as np

from . import _hevopt
from .errors import HevoptError, InfeasibleError, InputError, StrategyError
from .sweep import load_spec as sweep_spec
from .sweep import sweep

__all__ = [
    "Cycle",
    "DpResult",
    "HevoptError",
    "InfeasibleError",
    "InputError",
    "Problem",
    "RunResult",
    "StrategyError",
    "Vehicle",
    "bench",
    "cycles",
    "dp",
    "energy",
    "run",
    "sweep",
    "sweep_spec",
    "validate",
    "vehicles",
]

__version__: str = _hevopt.__version__

PathLike = Union[str, "os.PathLike[str]"]


class Vehicle:
    """A validated vehicle: a preset or a TOML file (see ``docs/guide.md``)."""

    __slots__ = ("_inner",)

    def __init__(self, inner: "_hevopt.Vehicle") -> None:
        self._inner = inner

    @staticmethod
    def load(name_or_path: PathLike) -> "Vehicle":
        """A preset by name (:func:`vehicles`) or a TOML file by path."""
        return Vehicle(_hevopt.Vehicle.load(os.fspath(name_or_path)))

    @staticmethod
    def from_toml(text: str, name: str = "vehicle.toml") -> "Vehicle":
        """A vehicle from TOML text; ``name`` names it in errors."""
        return Vehicle(_hevopt.Vehicle.from_toml(text, name))

    def to_toml(self) -> str:
        """The TOML text (a copy from :meth:`with_values` is re-serialised)."""
        return self._inner.to_toml()

    def with_values(self, values: Mapping[str, Any]) -> "Vehicle":
        """A validated copy with dotted keys set, e.g.
        ``{"battery.strings_in_parallel": 2, "motor.max_power_kw": 40.0}``;
        an unknown key or a value out of range raises :class:`InputError`
        naming the key."""
        return Vehicle(self._inner.with_values(dict(values)))

    def show(self) -> Dict[str, Any]:
        """``hevopt vehicle show --json``: the parameters and derived figures."""
        return json.loads(self._inner.show_json())

    def __str__(self) -> str:
        return self._inner.show_text()

    @property
    def name(self) -> str:
        return self._inner.name

    @property
    def architecture(self) -> str:
        """``conventional``, ``parallel_p2``, ``series``, ``power_split`` or ``none``."""
        return self._inner.architecture

    def __repr__(self) -> str:
        return repr(self._inner)


class Cycle:
    """A validated drive cycle: time [s], speed [m/s], grade [rad]."""

    __slots__ = ("_inner",)

    def __init__(
        self,
        time_s: Iterable[float],
        speed_mps: Iterable[float],
        grade: Optional[Iterable[float]] = None,
        name: str = "cycle",
    ) -> None:
        """A cycle from samples (NumPy arrays or sequences), validated like
        the CSV loader: increasing time, finite non-negative speeds."""
        as_list = lambda x: np.asarray(x, dtype=np.float64).ravel().tolist()  # noqa: E731
        self._inner = _hevopt.Cycle(
            as_list(time_s), as_list(speed_mps), None if grade is None else as_list(grade), name
        )

    @classmethod
    def _wrap(cls, inner: "_hevopt.Cycle") -> "Cycle":
        c = cls.__new__(cls)
        c._inner = inner
        return c

    @staticmethod
    def load(name_or_path: PathLike) -> "Cycle":
        """A standard cycle by name (:func:`cycles`) or a CSV file by path."""
        return Cycle._wrap(_hevopt.Cycle.load(os.fspath(name_or_path)))

    def stats(self) -> Dict[str, Any]:
        """Duration [s], distance [m], speeds [m/s], idle fraction, stops,
        accelerations [m/s²] (``hevopt cycle --json``'s ``cycle``)."""
        return json.loads(self._inner.stats_json())

    def to_csv(self) -> str:
        """The cycle as CSV text, in the loader's format."""
        return self._inner.to_csv()

    @property
    def name(self) -> str:
        return self._inner.name

    @property
    def time_s(self) -> np.ndarray:
        """Sample times [s], float64."""
        return self._inner.time_s

    @property
    def speed_mps(self) -> np.ndarray:
        """Speeds [m/s], float64."""
        return self._inner.speed_mps

    @property
    def grade(self) -> np.ndarray:
        """Road grade [rad], float64 (zeros when the cycle has none)."""
        return self._inner.grade

    def __len__(self) -> int:
        return len(self._inner)

    def __repr__(self) -> str:
        return repr(self._inner)


def _vehicle(v: Union[Vehicle, PathLike]) -> "_hevopt.Vehicle":
    return v._inner if isinstance(v, Vehicle) else Vehicle.load(v)._inner


def _cycle(c: Union[Cycle, PathLike]) -> "_hevopt.Cycle":
    return c._inner if isinstance(c, Cycle) else Cycle.load(c)._inner


def vehicles() -> List[str]:
    """The vehicle presets."""
    return list(_hevopt.vehicles())


def cycles() -> List[str]:
    """The standard cycles."""
    return list(_hevopt.cycles())


def energy(cycle: Union[Cycle, PathLike], vehicle: Union[Vehicle, PathLike]) -> Dict[str, Any]:
    """``hevopt cycle C --vehicle V --json``: the cycle's statistics, the
    vehicle's road load and the energy at the wheels (seed (2.7)–(2.12)) in
    ``energy_j`` [J] and ``energy_j_per_km`` [J/km]."""
    return json.loads(_hevopt.energy_json(_cycle(cycle), _vehicle(vehicle)))


class RunResult:
    """One strategy's run, replayed on the plant.

    The scalars of ``hevopt run --json`` are attributes (``fuel_g``,
    ``corrected_fuel_g``, ``corrected_fuel_l_per_100km``, ``soc_final``,
    ``delta_soc``, ``runtime_s``, ...; :attr:`report` has them all as a
    dict). :attr:`trajectory` maps column names (with units) to arrays, one
    value per step: ``control`` int64, ``engine_on`` bool, the rest float64
    with NaN where a quantity does not exist (the engine off, a machine the
    car lacks, no gear) — the columns of ``run --out``'s CSV. :attr:`audit` is the energy audit
    (the report's ``energy_j``, J): where the fuel's and the battery's energy
    went, loss by loss.
    """

    def __init__(self, report: Dict[str, Any], trajectory: Dict[str, np.ndarray], audit: Dict[str, Any]) -> None:
        self.report = report
        self.trajectory = trajectory
        self.audit = audit

    def __getattr__(self, name: str) -> Any:
        try:
            return self.__dict__["report"][name]
        except KeyError:
            raise AttributeError(f"RunResult has no attribute {name!r}") from None

    def __dir__(self) -> List[str]:
        return sorted(set(super().__dir__()) | set(self.report))

    def to_pandas(self) -> "Any":
        """The trajectory as a pandas DataFrame (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self.trajectory)

    def __repr__(self) -> str:
        r = self.report
        return (
            f"RunResult({r.get('vehicle')}/{r.get('cycle')}/{r.get('strategy')}: "
            f"corrected fuel {r.get('corrected_fuel_g', float('nan')):.2f} g)"
        )


def run(
    vehicle: Union[Vehicle, PathLike],
    cycle: Union[Cycle, PathLike],
    strategy: str = "dp",
    soc0: Optional[float] = None,
    threads: Optional[int] = None,
    max_memory_bytes: Optional[int] = None,
    **preset_overrides: Any,
) -> RunResult:
    """Runs a strategy (a preset name or a TOML file) on a vehicle and cycle
    (names, paths or objects), like ``hevopt run --json``.

    ``soc0`` is the initial SOC (default: the middle of the window);
    ``threads`` the threads of the stage table and DP (default: all cores;
    results do not depend on it). ``preset_overrides`` change the strategy
    preset's keys: ``soc_points=501`` sets ``dp.soc_points`` of the ``dp``
    preset; dotted keys are used as given. The GIL is released while it runs.
    """
    out = _hevopt.run(
        _vehicle(vehicle),
        _cycle(cycle),
        os.fspath(strategy),
        soc0,
        threads,
        preset_overrides or None,
        max_memory_bytes,
    )
    report = json.loads(out["report"])
    trajectory = dict(out["trajectory"])
    trajectory["control"] = trajectory["control"].astype(np.int64)
    trajectory["engine_on"] = trajectory["engine_on"] != 0.0
    return RunResult(report, trajectory, report.get("energy_j", {}))


def bench(
    vehicles: Optional[List[str]] = None,
    cycles: Optional[List[str]] = None,
    strategies: Optional[List[str]] = None,
    threads: Optional[int] = None,
    as_pandas: Optional[bool] = None,
) -> Any:
    """The benchmark matrix (``hevopt bench``): one row per vehicle × cycle ×
    strategy with its fuel, SOC and gap to DP, as ``results.json`` has them.

    A pandas DataFrame when pandas is installed (or ``as_pandas=True``), else
    a list of dicts. Ctrl-C stops it between runs (KeyboardInterrupt).
    """
    rows = json.loads(_hevopt.bench_json(vehicles, cycles, strategies, threads))
    if isinstance(rows, dict):
        rows = rows.get("rows", rows)
    return _rows_or_frame(rows, as_pandas)


def validate(
    vehicles: Optional[List[str]] = None,
    strategies: Optional[List[str]] = None,
    threads: Optional[int] = None,
    as_pandas: Optional[bool] = None,
) -> Any:
    """``hevopt validate``: the EPA procedures (FTP-75 with its cold start and
    bags, HWFET, US06) on the validated presets (``vehicles``; None: all)
    with ``strategies`` (None: dp, ecms, aecms), against EPA's measurements
    of their own test vehicles and, out of sample, of their siblings
    (``role``). One row per test vehicle × test × strategy, with the keys of
    ``docs/validation.md``.

    A pandas DataFrame when pandas is installed (or ``as_pandas=True``), else
    a list of dicts. Ctrl-C stops it between runs (KeyboardInterrupt).
    """
    rows = json.loads(_hevopt.validate_json(vehicles, strategies, threads))["rows"]
    return _rows_or_frame(rows, as_pandas)


def _rows_or_frame(rows: List[Dict[str, Any]], as_pandas: Optional[bool]) -> Any:
    """``rows`` as a pandas DataFrame when pandas is installed (or
    ``as_pandas=True``), as they are otherwise or with ``as_pandas=False``."""
    if as_pandas is False:
        return rows
    try:
        import pandas as pd
    except ImportError:
        if as_pandas:
            raise
        return rows
    return pd.DataFrame(rows)


class Problem:
    """The one-state DP problem of a vehicle on a cycle: the embedded
    model's stage table (fuel rate and battery power of every step and
    control) and the battery, as the ``.npz`` problem file holds it
    (``docs/formats.md``)."""

    __slots__ = ("_inner",)

    def __init__(
        self,
        vehicle: Union[Vehicle, PathLike],
        cycle: Union[Cycle, PathLike],
        soc0: Optional[float] = None,
        split_levels: Optional[int] = None,
        power_levels: Optional[int] = None,
        gear: str = "schedule",
        max_memory_bytes: Optional[int] = None,
    ) -> None:
        self._inner = _hevopt.Problem(
            _vehicle(vehicle), _cycle(cycle), soc0, split_levels, power_levels, gear, max_memory_bytes
        )

    @classmethod
    def _wrap(cls, inner: "_hevopt.Problem") -> "Problem":
        p = cls.__new__(cls)
        p._inner = inner
        return p

    @staticmethod
    def from_npz(path: PathLike) -> "Problem":
        """A problem file (``hevopt problem export`` or :meth:`to_npz`)."""
        return Problem._wrap(_hevopt.Problem.from_npz(os.fspath(path)))

    @staticmethod
    def from_arrays(arrays: Mapping[str, Any], name: str = "arrays") -> "Problem":
        """A problem from arrays named like the file's, validated like it."""
        return Problem._wrap(_hevopt.Problem.from_arrays(dict(arrays), name))

    def to_npz(self, path: PathLike) -> None:
        """Writes the ``.npz`` file."""
        self._inner.to_npz(os.fspath(path))

    def arrays(self) -> Dict[str, Any]:
        """The ``.npz`` arrays by name: float64 arrays, the scalars as floats."""
        return dict(self._inner.arrays())

    @property
    def n_steps(self) -> int:
        return self._inner.n_steps

    @property
    def n_controls(self) -> int:
        return self._inner.n_controls

    def __repr__(self) -> str:
        return repr(self._inner)


class DpResult:
    """DP's optimum of a problem: ``fuel_g`` (the plan's fuel on the embedded
    model, g), ``cost_to_go_initial_g`` (J₀ on the grid), ``soc_initial``,
    ``soc_final``, ``engine_starts``, ``transitions``, ``runtime_s``;
    ``controls`` (int64, one per step) and ``soc`` (float64, the SOC after each step);
    ``cost_to_go`` (a dict of arrays, when asked: ``soc_grid``,
    ``cost_to_go_g``, ``policy``, ``interval_min``, ``interval_max`` and, with
    the engine state, the engine-on maps) or ``None``."""

    def __init__(self, values: Dict[str, Any]) -> None:
        self.cost_to_go: Optional[Dict[str, np.ndarray]] = values.pop("cost_to_go", None)
        self.__dict__.update(values)

    def __repr__(self) -> str:
        return f"DpResult(fuel {self.fuel_g:.3f} g, SOC {self.soc_initial:.4f} → {self.soc_final:.4f})"


def dp(
    problem: Union[Problem, PathLike, Mapping[str, Any]],
    soc_points: int = 1001,
    threads: Optional[int] = None,
    cost_to_go: bool = False,
    cost_to_go_points: int = 201,
    max_memory_bytes: Optional[int] = None,
) -> DpResult:
    """DP on a problem (a :class:`Problem`, a ``.npz`` path or a dict of its
    arrays), like ``hevopt dp --problem``; in memory, no file written. The
    GIL is released while it solves."""
    if isinstance(problem, Problem):
        inner = problem._inner
    elif isinstance(problem, Mapping):
        inner = _hevopt.Problem.from_arrays(dict(problem), "arrays")
    else:
        inner = _hevopt.Problem.from_npz(os.fspath(problem))
    return DpResult(
        dict(_hevopt.dp(inner, soc_points, threads, cost_to_go, cost_to_go_points, max_memory_bytes))
    )
