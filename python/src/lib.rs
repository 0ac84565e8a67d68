//! The extension module `hevopt._hevopt`: conversions between Python and
//! the hevopt library, nothing else. Every figure comes from the library;
//! reports cross as the CLI's JSON text (the package parses it), trajectories
//! and problems as NumPy arrays. The Python package `hevopt` wraps these in
//! its documented API.

use std::sync::atomic::{AtomicBool, Ordering};

use hevopt::Threads;
use hevopt::benchmark::{Matrix, MatrixSpec};
use hevopt::cycle::{BUILTIN_NAMES, DriveCycle};
use hevopt::memory::MemoryLimit;
use hevopt::powertrain::GearChoice;
use hevopt::report::{self, RunReport};
use hevopt::source::Source;
use hevopt::strategy::npz::{self, ArrayValues, NamedArray};
use hevopt::strategy::{
    self, GearOnly, Problem as StrategyProblem, ProblemOptions, Silent, Strategy,
};
use hevopt::validation;
use hevopt::vehicle::{PRESET_NAMES, VehicleText};
use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

mod errors;

use errors::Failure;

/// A validated vehicle and the TOML text it was read from.
#[pyclass(name = "Vehicle", module = "hevopt._hevopt", frozen)]
struct Vehicle {
    text: VehicleText,
    vehicle: hevopt::vehicle::Vehicle,
}

impl Vehicle {
    fn from_text(text: VehicleText) -> PyResult<Self> {
        let vehicle = text.parse().map_err(Failure::from)?;
        Ok(Self { text, vehicle })
    }
}

#[pymethods]
impl Vehicle {
    /// A preset by name, or a TOML file by path.
    #[staticmethod]
    fn load(name_or_path: &str) -> PyResult<Self> {
        Self::from_text(VehicleText::load(name_or_path).map_err(Failure::from)?)
    }

    /// A vehicle from TOML text; `name` names it in errors.
    #[staticmethod]
    #[pyo3(signature = (text, name = "vehicle.toml"))]
    fn from_toml(text: &str, name: &str) -> PyResult<Self> {
        Self::from_text(VehicleText {
            source: Source::Text(name.to_string()),
            text: text.to_string(),
            base_dir: None,
        })
    }

    /// The TOML text.
    fn to_toml(&self) -> String {
        self.text.text.clone()
    }

    /// A validated copy with dotted keys set.
    fn with_values(&self, values: &Bound<'_, PyDict>) -> PyResult<Self> {
        let values = toml_values(values)?;
        Self::from_text(self.text.with_values(&values).map_err(Failure::from)?)
    }

    /// `hevopt vehicle show --json`.
    fn show_json(&self) -> String {
        report::vehicle_json(&self.vehicle)
    }

    /// `hevopt vehicle show`.
    fn show_text(&self) -> String {
        report::vehicle_text(&self.vehicle)
    }

    #[getter]
    fn name(&self) -> String {
        self.vehicle.name.clone()
    }

    #[getter]
    fn architecture(&self) -> &'static str {
        self.vehicle.architecture.as_str()
    }

    #[getter]
    fn source(&self) -> String {
        self.text.source.to_string()
    }

    fn __repr__(&self) -> String {
        format!(
            "Vehicle({:?}, {}, from {})",
            self.vehicle.name,
            self.vehicle.architecture.as_str(),
            self.text.source
        )
    }
}

/// A validated drive cycle.
#[pyclass(name = "Cycle", module = "hevopt._hevopt", frozen)]
struct Cycle {
    cycle: DriveCycle,
}

#[pymethods]
impl Cycle {
    /// A cycle from time [s], speed [m/s] and grade [rad] samples, validated
    /// like a CSV file.
    #[new]
    #[pyo3(signature = (time_s, speed_mps, grade = None, name = "cycle"))]
    fn new(
        time_s: Vec<f64>,
        speed_mps: Vec<f64>,
        grade: Option<Vec<f64>>,
        name: &str,
    ) -> PyResult<Self> {
        let cycle = DriveCycle::new(name, time_s, speed_mps, grade.unwrap_or_default(), None)
            .map_err(Failure::from)?;
        Ok(Self { cycle })
    }

    /// A standard cycle by name, or a CSV file by path.
    #[staticmethod]
    fn load(name_or_path: &str) -> PyResult<Self> {
        let cycle = DriveCycle::load(name_or_path).map_err(Failure::from)?;
        Ok(Self { cycle })
    }

    /// `hevopt cycle --json`'s statistics.
    fn stats_json(&self) -> PyResult<String> {
        json(&report::CycleSummary::new(&self.cycle))
    }

    /// The cycle as CSV text (the loader's format).
    fn to_csv(&self) -> String {
        self.cycle.to_csv_string()
    }

    #[getter]
    fn name(&self) -> String {
        self.cycle.name().to_string()
    }

    #[getter]
    fn time_s<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        self.cycle.time_s().to_vec().into_pyarray(py).into_any()
    }

    #[getter]
    fn speed_mps<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        self.cycle.speed_mps().to_vec().into_pyarray(py).into_any()
    }

    #[getter]
    fn grade<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let n = self.cycle.len();
        let grade = self.cycle.grade();
        let values = if grade.is_empty() {
            vec![0.0; n]
        } else {
            grade.to_vec()
        };
        values.into_pyarray(py).into_any()
    }

    fn __len__(&self) -> usize {
        self.cycle.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Cycle({:?}, {} samples)",
            self.cycle.name(),
            self.cycle.len()
        )
    }
}

/// The one-state DP problem of a vehicle on a cycle (the `.npz` problem).
#[pyclass(name = "Problem", module = "hevopt._hevopt", frozen)]
struct Problem {
    input: strategy::dp::DpInput,
    source: String,
}

#[pymethods]
impl Problem {
    /// The embedded problem of `vehicle` on `cycle`.
    #[new]
    #[allow(clippy::too_many_arguments)] // the Python signature's keywords
    #[pyo3(signature = (vehicle, cycle, soc0 = None, split_levels = None, power_levels = None, gear = "schedule", max_memory_bytes = None))]
    fn new(
        py: Python<'_>,
        vehicle: PyRef<'_, Vehicle>,
        cycle: PyRef<'_, Cycle>,
        soc0: Option<f64>,
        split_levels: Option<usize>,
        power_levels: Option<usize>,
        gear: &str,
        max_memory_bytes: Option<u64>,
    ) -> PyResult<Self> {
        let mut options = ProblemOptions {
            soc_initial: soc0,
            max_memory_bytes,
            ..ProblemOptions::default()
        };
        let c = &mut options.controls;
        c.split_levels = split_levels.unwrap_or(c.split_levels);
        c.power_levels = power_levels.unwrap_or(c.power_levels);
        c.gear = match gear {
            "schedule" => GearChoice::Schedule,
            "control" => GearChoice::Control,
            other => {
                return Err(errors::value(format!(
                    "gear must be \"schedule\" or \"control\", found {other:?}"
                )));
            }
        };
        let (v, c) = (vehicle.vehicle.clone(), cycle.cycle.clone());
        let source = format!("{} on {}", v.name, c.name());
        let input = detached(py, move || {
            let problem = StrategyProblem::new(v, c, options)?;
            Ok(strategy::dp::DpInput::from_problem(&problem)?)
        })?;
        Ok(Self { input, source })
    }

    /// A problem file.
    #[staticmethod]
    fn from_npz(path: &str) -> PyResult<Self> {
        let input = npz::read(std::path::Path::new(path)).map_err(Failure::from)?;
        Ok(Self {
            input,
            source: path.to_string(),
        })
    }

    /// A problem from a dict of arrays named like the file's.
    #[staticmethod]
    #[pyo3(signature = (arrays, name = "arrays"))]
    fn from_arrays(arrays: &Bound<'_, PyDict>, name: &str) -> PyResult<Self> {
        let mut named = Vec::with_capacity(arrays.len());
        for (key, value) in arrays.iter() {
            let key: String = key.extract()?;
            let array = numpy_f64(&value).map_err(|_| {
                errors::value(format!("{name}: array `{key}` must be numeric (f64)"))
            })?;
            named.push(NamedArray {
                name: key,
                shape: array.0,
                values: ArrayValues::F64(array.1),
            });
        }
        let input = npz::from_arrays(name, named).map_err(Failure::from)?;
        Ok(Self {
            input,
            source: name.to_string(),
        })
    }

    /// Writes the `.npz` file.
    fn to_npz(&self, path: &str) -> PyResult<()> {
        npz::write(&self.input, std::path::Path::new(path))
            .map_err(|e| Failure::Write(e.to_string()).into())
    }

    /// The `.npz` arrays, as NumPy arrays by name.
    fn arrays<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        arrays_dict(py, npz::problem_arrays(&self.input))
    }

    #[getter]
    fn n_steps(&self) -> usize {
        self.input.n_steps()
    }

    #[getter]
    fn n_controls(&self) -> usize {
        self.input.n_controls
    }

    fn __repr__(&self) -> String {
        format!(
            "Problem({}: {} steps × {} controls)",
            self.source,
            self.input.n_steps(),
            self.input.n_controls
        )
    }
}

/// The vehicle presets.
#[pyfunction]
fn vehicles() -> Vec<&'static str> {
    PRESET_NAMES.to_vec()
}

/// The standard cycles.
#[pyfunction]
fn cycles() -> Vec<&'static str> {
    BUILTIN_NAMES.to_vec()
}

/// `hevopt cycle C --vehicle V --json`: the cycle, the vehicle's road load
/// and the energy at the wheels.
#[pyfunction]
fn energy_json(cycle: PyRef<'_, Cycle>, vehicle: PyRef<'_, Vehicle>) -> PyResult<String> {
    json(&report::CycleReport::new(&cycle.cycle, &vehicle.vehicle))
}

/// A strategy run: `run --json`'s report (JSON text, the energy audit in
/// its `energy_j`) and the trajectory's columns as arrays.
#[pyfunction]
#[allow(clippy::too_many_arguments)] // the Python signature's keywords
#[pyo3(signature = (vehicle, cycle, strategy, soc0 = None, threads = None, overrides = None, max_memory_bytes = None))]
fn run<'py>(
    py: Python<'py>,
    vehicle: PyRef<'_, Vehicle>,
    cycle: PyRef<'_, Cycle>,
    strategy: &str,
    soc0: Option<f64>,
    threads: Option<usize>,
    overrides: Option<&Bound<'_, PyDict>>,
    max_memory_bytes: Option<u64>,
) -> PyResult<Bound<'py, PyDict>> {
    let values = match overrides {
        Some(d) => toml_values(d)?,
        None => Vec::new(),
    };
    let (v, c) = (vehicle.vehicle.clone(), cycle.cycle.clone());
    let strategy = strategy.to_string();
    let (report, columns) = detached(py, move || {
        Threads::from_count(threads.unwrap_or(0)).install(|| {
            let has_battery = v.battery.is_some();
            let mut chosen: Box<dyn Strategy> = if has_battery {
                strategy::preset::load_with(&strategy, &values)?
            } else {
                Box::new(GearOnly)
            };
            if let Some(bytes) = max_memory_bytes {
                chosen.limit_memory(bytes);
            }
            let options = ProblemOptions {
                soc_initial: soc0,
                max_memory_bytes,
                ..ProblemOptions::default()
            };
            let tolerance = options.soc_tolerance;
            let problem = StrategyProblem::new(v, c, options)?;
            let result = strategy::run(&problem, chosen.as_ref(), &mut Silent)?;
            let report = RunReport::new(&result, has_battery, tolerance).to_json();
            let columns = report::trajectory_columns(&problem.demands, &result.replay);
            Ok((report, columns))
        })
    })?;
    let out = PyDict::new(py);
    out.set_item("report", report)?;
    let trajectory = PyDict::new(py);
    for c in columns {
        trajectory.set_item(c.name, c.values.into_pyarray(py))?;
    }
    out.set_item("trajectory", trajectory)?;
    Ok(out)
}

/// The benchmark matrix: `results.json`'s rows as JSON text. Stops between
/// runs on Ctrl-C (KeyboardInterrupt).
#[pyfunction]
#[pyo3(signature = (vehicles = None, cycles = None, strategies = None, threads = None))]
fn bench_json(
    py: Python<'_>,
    vehicles: Option<Vec<String>>,
    cycles: Option<Vec<String>>,
    strategies: Option<Vec<String>>,
    threads: Option<usize>,
) -> PyResult<String> {
    let defaults = MatrixSpec::default();
    let spec = MatrixSpec {
        vehicles: vehicles.unwrap_or(defaults.vehicles),
        cycles: cycles.unwrap_or(defaults.cycles),
        strategies: strategies.unwrap_or(defaults.strategies),
        options: defaults.options,
    };
    let matrix = Matrix::load(&spec).map_err(Failure::from)?;
    let rows = interruptible(py, threads, |stop| Ok(matrix.run_until(stop, &|_| {})?))?;
    Ok(hevopt::benchmark::to_json(&rows))
}

/// `hevopt validate`: the EPA procedures on the validated presets (all when
/// `vehicles` is None) with `strategies` (None: DP, ECMS, A-ECMS), against
/// EPA's measurements, as JSON text (`docs/validation.md`). Stops between
/// runs on Ctrl-C (KeyboardInterrupt).
#[pyfunction]
#[pyo3(signature = (vehicles = None, strategies = None, threads = None))]
fn validate_json(
    py: Python<'_>,
    vehicles: Option<Vec<String>>,
    strategies: Option<Vec<String>>,
    threads: Option<usize>,
) -> PyResult<String> {
    let presets = vehicles.unwrap_or_default();
    let strategies: Vec<String> = strategies.unwrap_or_else(|| {
        validation::STRATEGIES
            .iter()
            .map(|s| s.to_string())
            .collect()
    });
    let rows = interruptible(py, threads, |stop| {
        let names: Vec<&str> = strategies.iter().map(String::as_str).collect();
        validation::validate_until(&presets, &names, stop).map_err(Failure::from)
    })?;
    Ok(validation::to_json(&rows))
}

/// Runs `f` without the GIL in a thread of its own while this one checks
/// for Ctrl-C (only the main thread sees Python's signals): on
/// KeyboardInterrupt `f`'s stop flag is set, the runs under way finish,
/// and the interrupt is raised.
fn interruptible<T: Send>(
    py: Python<'_>,
    threads: Option<usize>,
    f: impl FnOnce(&AtomicBool) -> Result<T, Failure> + Send,
) -> PyResult<T> {
    let stop = AtomicBool::new(false);
    let done = AtomicBool::new(false);
    let (result, interrupt) = py.detach(|| {
        std::thread::scope(|scope| {
            let work = scope.spawn(|| {
                let result =
                    caught(|| Threads::from_count(threads.unwrap_or(0)).install(|| f(&stop)));
                done.store(true, Ordering::Release);
                result
            });
            let mut interrupt = None;
            while !done.load(Ordering::Acquire) {
                std::thread::sleep(std::time::Duration::from_millis(50));
                if interrupt.is_none()
                    && let Err(e) = Python::attach(|py| py.check_signals())
                {
                    stop.store(true, Ordering::Release);
                    interrupt = Some(e);
                }
            }
            let result = work
                .join()
                .unwrap_or_else(|_| Err(Failure::Internal("the worker thread panicked".into())));
            (result, interrupt)
        })
    });
    match interrupt {
        Some(e) => Err(e),
        None => result.map_err(PyErr::from),
    }
}

/// A validated sweep spec (`docs/sweeps.md`) and its text, which a
/// cluster's workers parse again.
#[pyclass(name = "SweepSpec", module = "hevopt._hevopt", frozen)]
struct SweepSpec {
    spec: hevopt::sweep::SweepSpec,
    text: String,
    name: String,
    base_dir: Option<String>,
}

#[pymethods]
impl SweepSpec {
    /// A spec file.
    #[staticmethod]
    fn load(path: &str) -> PyResult<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            Failure::from(hevopt::sweep::SweepError::Results {
                path: path.into(),
                message: e.to_string(),
            })
        })?;
        let base_dir = std::path::Path::new(path)
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .map(|p| p.display().to_string());
        Self::from_toml(&text, path, base_dir)
    }

    /// A spec from TOML text; relative vehicle paths are read from `base_dir`.
    #[staticmethod]
    #[pyo3(signature = (text, name = "sweep.toml", base_dir = None))]
    fn from_toml(text: &str, name: &str, base_dir: Option<String>) -> PyResult<Self> {
        let source = Source::File(name.into());
        let spec = hevopt::sweep::SweepSpec::parse(
            source,
            text,
            base_dir.as_deref().map(std::path::Path::new),
        )
        .map_err(Failure::from)?;
        Ok(Self {
            spec,
            text: text.to_string(),
            name: name.to_string(),
            base_dir,
        })
    }

    /// The spec's text, name and folder: what a worker needs to parse it.
    fn parts(&self) -> (String, String, Option<String>) {
        (self.text.clone(), self.name.clone(), self.base_dir.clone())
    }

    #[getter]
    fn name(&self) -> String {
        self.spec.name.clone()
    }

    #[getter]
    fn n_designs(&self) -> usize {
        hevopt::sweep::designs(&self.spec).len()
    }

    #[getter]
    fn axes(&self) -> Vec<String> {
        self.spec.axes.iter().map(|a| a.key.clone()).collect()
    }

    #[getter]
    fn cycles(&self) -> Vec<String> {
        self.spec.cycles.clone()
    }

    #[getter]
    fn strategies(&self) -> Vec<String> {
        self.spec.strategies.clone()
    }

    #[getter]
    fn fingerprint(&self) -> String {
        self.spec.fingerprint.clone()
    }
}

/// `hevopt sweep SPEC --out DIR [--shard I/N] [--resume]`; Ctrl-C stops it
/// between runs (the rows written stay; `resume` continues).
#[pyfunction]
#[pyo3(signature = (spec, out, threads = None, shard = (1, 1), resume = false))]
fn sweep_run<'py>(
    py: Python<'py>,
    spec: PyRef<'_, SweepSpec>,
    out: &str,
    threads: Option<usize>,
    shard: (usize, usize),
    resume: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let options = hevopt::sweep::RunOptions { shard, resume };
    let dir = std::path::PathBuf::from(out);
    let spec = &spec.spec;
    let summary = interruptible(py, threads, |stop| {
        Ok(hevopt::sweep::run(spec, &dir, options, stop, &|_| {})?)
    })?;
    let d = PyDict::new(py);
    d.set_item("runs", summary.runs)?;
    d.set_item("resumed", summary.resumed)?;
    d.set_item("done", summary.done)?;
    d.set_item("designs", summary.designs)?;
    Ok(d)
}

/// The rows (JSON text, a list) of the designs `indices`, without files:
/// one task of a cluster's sweep.
#[pyfunction]
#[pyo3(signature = (spec, indices, threads = None))]
fn sweep_rows_json(
    py: Python<'_>,
    spec: PyRef<'_, SweepSpec>,
    indices: Vec<usize>,
    threads: Option<usize>,
) -> PyResult<String> {
    let spec = &spec.spec;
    let rows = detached(py, || {
        Threads::from_count(threads.unwrap_or(0)).install(|| {
            let runner = hevopt::sweep::Runner::new(spec)?;
            Ok(runner.rows(&indices)?)
        })
    })?;
    json(&rows)
}

/// Writes a whole sweep's rows (JSON text, a list) to `out` like the CLI.
#[pyfunction]
fn sweep_write(
    py: Python<'_>,
    spec: PyRef<'_, SweepSpec>,
    out: &str,
    rows_json: &str,
) -> PyResult<()> {
    let rows: Vec<hevopt::sweep::SweepRow> =
        serde_json::from_str(rows_json).map_err(|e| errors::value(format!("sweep rows: {e}")))?;
    let (spec, dir) = (&spec.spec, std::path::PathBuf::from(out));
    detached(py, || Ok(hevopt::sweep::write_results(spec, &dir, rows)?))
}

/// DP on a problem: the optimum, its plan and, when asked, the cost-to-go
/// map on `cost_to_go_points` SOCs.
#[pyfunction]
#[pyo3(signature = (problem, soc_points = 1001, threads = None, cost_to_go = false, cost_to_go_points = 201, max_memory_bytes = None))]
fn dp<'py>(
    py: Python<'py>,
    problem: PyRef<'_, Problem>,
    soc_points: usize,
    threads: Option<usize>,
    cost_to_go: bool,
    cost_to_go_points: usize,
    max_memory_bytes: Option<u64>,
) -> PyResult<Bound<'py, PyDict>> {
    let input = &problem.input;
    let limit = MemoryLimit::or_machine(max_memory_bytes);
    let (solution, runtime_s, ctg) = detached(py, || {
        Threads::from_count(threads.unwrap_or(0)).install(|| {
            if cost_to_go {
                let estimate = strategy::dp::memory_estimate_bytes(input, soc_points)
                    + npz::cost_to_go_memory_bytes(input, cost_to_go_points);
                let what = || {
                    format!(
                        "{} with its cost-to-go",
                        strategy::dp::describe_solve(input, soc_points)
                    )
                };
                limit.check(what, estimate)?;
            }
            let start = std::time::Instant::now();
            let solution = strategy::dp::solve_within(input, soc_points, limit, &mut Silent)?;
            let runtime_s = start.elapsed().as_secs_f64();
            let ctg =
                cost_to_go.then(|| npz::cost_to_go_arrays(input, &solution, cost_to_go_points));
            Ok((solution, runtime_s, ctg))
        })
    })?;
    let out = PyDict::new(py);
    out.set_item("fuel_g", solution.fuel_g)?;
    out.set_item("soc_initial", input.soc_initial)?;
    out.set_item(
        "soc_final",
        solution.soc.last().copied().unwrap_or(input.soc_initial),
    )?;
    out.set_item("cost_to_go_initial_g", solution.cost_to_go_initial_g)?;
    out.set_item("soc_points", solution.soc_points)?;
    out.set_item("transitions", solution.transitions)?;
    out.set_item("engine_starts", solution.engine_starts)?;
    out.set_item("runtime_s", runtime_s)?;
    out.set_item("threads", Threads::from_count(threads.unwrap_or(0)).count())?;
    let controls: Vec<i64> = solution.controls.iter().map(|&u| u as i64).collect();
    out.set_item("controls", controls.into_pyarray(py))?;
    out.set_item("soc", solution.soc.clone().into_pyarray(py))?;
    if let Some(arrays) = ctg {
        out.set_item("cost_to_go", arrays_dict(py, arrays)?)?;
    }
    Ok(out)
}

/// Runs `f` without the GIL, a panic caught as an error.
fn detached<T: Send>(py: Python<'_>, f: impl FnOnce() -> Result<T, Failure> + Send) -> PyResult<T> {
    py.detach(|| caught(f)).map_err(PyErr::from)
}

/// `f`'s result, a panic as [`Failure::Internal`].
fn caught<T>(f: impl FnOnce() -> Result<T, Failure>) -> Result<T, Failure> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|panic| {
        let message = panic
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| panic.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic".into());
        Err(Failure::Internal(message))
    })
}

fn json(value: &impl serde::Serialize) -> PyResult<String> {
    serde_json::to_string(value).map_err(|e| Failure::Internal(e.to_string()).into())
}

/// A dict of NumPy arrays from named arrays, each of its shape.
fn arrays_dict(py: Python<'_>, arrays: Vec<NamedArray>) -> PyResult<Bound<'_, PyDict>> {
    let out = PyDict::new(py);
    for a in arrays {
        let array = match a.values {
            ArrayValues::F64(v) => v.into_pyarray(py).reshape(a.shape)?.into_any(),
            ArrayValues::I64(v) => v.into_pyarray(py).reshape(a.shape)?.into_any(),
        };
        // A 0-d array as a Python float, like numpy.load(...)[name][()].
        if array.cast::<PyArrayDyn<f64>>().is_ok_and(|x| x.ndim() == 0) {
            out.set_item(&a.name, array.call_method0("item")?)?;
        } else {
            out.set_item(&a.name, array)?;
        }
    }
    Ok(out)
}

/// A NumPy array (or anything `numpy.asarray` takes) as its shape and f64
/// values in row-major order.
fn numpy_f64(value: &Bound<'_, PyAny>) -> PyResult<(Vec<usize>, Vec<f64>)> {
    let np = value.py().import("numpy")?;
    // `numpy.array(..., order="C")` keeps a 0-d scalar 0-d (ascontiguousarray would not).
    let kwargs = PyDict::new(value.py());
    kwargs.set_item("dtype", "float64")?;
    kwargs.set_item("order", "C")?;
    let array = np.call_method("array", (value,), Some(&kwargs))?;
    let array = array.cast_into::<PyArrayDyn<f64>>()?;
    let readonly = array.readonly();
    let shape = readonly.shape().to_vec();
    let values = readonly.as_slice()?.to_vec();
    Ok((shape, values))
}

/// Dotted keys and their values from a dict, as TOML values.
fn toml_values(values: &Bound<'_, PyDict>) -> PyResult<Vec<(String, toml::Value)>> {
    values
        .iter()
        .map(|(k, v)| {
            let key: String = k.extract()?;
            let value = toml_value(&v).ok_or_else(|| {
                errors::value(format!(
                    "`{key}`: a number, bool, string or list of them expected, found {}",
                    v.get_type()
                ))
            })?;
            Ok((key, value))
        })
        .collect()
}

fn toml_value(v: &Bound<'_, PyAny>) -> Option<toml::Value> {
    if v.is_instance_of::<PyBool>() {
        return v.extract().ok().map(toml::Value::Boolean);
    }
    if v.is_instance_of::<PyInt>() {
        return v.extract().ok().map(toml::Value::Integer);
    }
    if v.is_instance_of::<PyFloat>() {
        return v.extract().ok().map(toml::Value::Float);
    }
    if v.is_instance_of::<PyString>() {
        return v.extract().ok().map(toml::Value::String);
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<Bound<'_, PyAny>> = v.try_iter().ok()?.collect::<PyResult<_>>().ok()?;
        return items
            .iter()
            .map(toml_value)
            .collect::<Option<Vec<_>>>()
            .map(toml::Value::Array);
    }
    // NumPy scalars: integer kinds as integers, the rest as floats.
    if let Ok(i) = v.call_method0("__index__").and_then(|i| i.extract::<i64>()) {
        return Some(toml::Value::Integer(i));
    }
    v.call_method0("__float__")
        .and_then(|f| f.extract::<f64>())
        .ok()
        .map(toml::Value::Float)
}

#[pymodule]
fn _hevopt(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Vehicle>()?;
    m.add_class::<Cycle>()?;
    m.add_class::<Problem>()?;
    m.add_class::<SweepSpec>()?;
    m.add_function(wrap_pyfunction!(sweep_run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_rows_json, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_write, m)?)?;
    m.add_function(wrap_pyfunction!(vehicles, m)?)?;
    m.add_function(wrap_pyfunction!(cycles, m)?)?;
    m.add_function(wrap_pyfunction!(energy_json, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(bench_json, m)?)?;
    m.add_function(wrap_pyfunction!(validate_json, m)?)?;
    m.add_function(wrap_pyfunction!(dp, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
