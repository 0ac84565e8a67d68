//! The library's errors as Python exceptions (`hevopt.errors`): bad input
//! as `InputError` with the file, line and key where the library knows
//! them, steps a vehicle cannot follow as `InfeasibleError` with the steps,
//! a strategy that finds no answer as `StrategyError`, and a panic as
//! `HevoptError` — never a panic across the boundary.

use hevopt::benchmark::{MatrixError, Stopped};
use hevopt::cycle::CycleError;
use hevopt::memory::MemoryError;
use hevopt::powertrain::stage::InfeasibleStep;
use hevopt::source::Source;
use hevopt::strategy::dp::DpError;
use hevopt::strategy::npz::NpzError;
use hevopt::strategy::preset::PresetError;
use hevopt::strategy::{ProblemError, StrategyError};
use hevopt::sweep::SweepError;
use hevopt::validation::ValidationError;
use hevopt::vehicle::VehicleError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Why a call failed, before it becomes a Python exception (which needs
/// the GIL).
pub enum Failure {
    /// Bad input, and where.
    Input {
        message: String,
        file: Option<String>,
        line: Option<usize>,
        key: Option<String>,
    },
    /// Steps the vehicle cannot follow.
    Infeasible {
        message: String,
        steps: Vec<InfeasibleStep>,
    },
    /// The strategy found no answer (no charge-sustaining factor, no control
    /// within the battery's limits).
    Strategy(String),
    /// A file could not be written.
    Write(String),
    /// A panic or a serialisation failure: a bug.
    Internal(String),
    /// Stopped between runs (Ctrl-C).
    Stopped,
}

impl Failure {
    fn input(message: impl ToString) -> Self {
        Self::Input {
            message: message.to_string(),
            file: None,
            line: None,
            key: None,
        }
    }

    fn located(
        message: impl ToString,
        file: &Source,
        line: Option<usize>,
        key: Option<String>,
    ) -> Self {
        Self::Input {
            message: message.to_string(),
            file: Some(file.to_string()),
            line,
            key,
        }
    }
}

/// A `ValueError` for an argument the bindings check themselves.
pub fn value(message: String) -> PyErr {
    Failure::input(message).into()
}

impl From<VehicleError> for Failure {
    fn from(e: VehicleError) -> Self {
        match &e {
            VehicleError::Syntax {
                source_name,
                line,
                key,
                ..
            } => Self::located(&e, source_name, *line, key.clone()),
            VehicleError::Invalid {
                source_name,
                line,
                key,
                ..
            } => Self::located(&e, source_name, Some(*line), Some(key.clone())),
            VehicleError::Io { source_name, .. } => Self::located(&e, source_name, None, None),
            VehicleError::Unknown { .. } => Self::input(&e),
        }
    }
}

impl From<CycleError> for Failure {
    fn from(e: CycleError) -> Self {
        let line = |l: u64| usize::try_from(l).ok().filter(|&l| l > 0);
        match &e {
            CycleError::RowLength {
                source_name,
                line: l,
                ..
            }
            | CycleError::BadValue {
                source_name,
                line: l,
                ..
            }
            | CycleError::TimeNotIncreasing {
                source_name,
                line: l,
                ..
            }
            | CycleError::Csv {
                source_name,
                line: l,
                ..
            } => Self::located(&e, source_name, line(*l), None),
            CycleError::MissingColumn { source_name, .. }
            | CycleError::UnknownColumn { source_name, .. }
            | CycleError::DuplicateColumn { source_name, .. } => {
                Self::located(&e, source_name, Some(1), None)
            }
            CycleError::Io { source_name, .. }
            | CycleError::TooFewSamples { source_name, .. }
            | CycleError::Invalid { source_name, .. } => Self::located(&e, source_name, None, None),
            _ => Self::input(&e),
        }
    }
}

impl From<PresetError> for Failure {
    fn from(e: PresetError) -> Self {
        match &e {
            PresetError::Invalid {
                source_name,
                line,
                key,
                ..
            } => Self::located(&e, source_name, *line, key.clone()),
            PresetError::Io { source_name, .. } => Self::located(&e, source_name, None, None),
            PresetError::Unknown { .. } => Self::input(&e),
        }
    }
}

impl From<ValidationError> for Failure {
    fn from(e: ValidationError) -> Self {
        match e {
            ValidationError::Data { line, .. } => Self::Input {
                message: e.to_string(),
                file: Some("validation/epa_tests.csv".into()),
                line: Some(line),
                key: None,
            },
            ValidationError::Vehicle(v) => Self::from(v),
            ValidationError::Cycle(c) => Self::from(c),
            ValidationError::Problem(p) => Self::from(p),
            ValidationError::Preset(p) => Self::from(p),
            ValidationError::NotValidated(_) => Self::input(e),
            ValidationError::Stopped => Self::Stopped,
            ValidationError::Trace(_)
            | ValidationError::WarmUp { .. }
            | ValidationError::Strategy { .. } => Self::Strategy(e.to_string()),
        }
    }
}

impl From<ProblemError> for Failure {
    fn from(e: ProblemError) -> Self {
        let message = e.to_string();
        match e {
            ProblemError::CannotFollow { steps, .. } => Self::Infeasible { message, steps },
            _ => Self::input(message),
        }
    }
}

impl From<StrategyError> for Failure {
    fn from(e: StrategyError) -> Self {
        match e {
            StrategyError::Parameter(p) => Self::Input {
                message: p.to_string(),
                file: None,
                line: None,
                key: Some(p.key.clone()),
            },
            StrategyError::Dp(d) => Self::from(*d),
            other => Self::Strategy(other.to_string()),
        }
    }
}

impl From<DpError> for Failure {
    fn from(e: DpError) -> Self {
        match e {
            DpError::Input(p) => Self::Input {
                message: format!("DP input: {p}"),
                file: None,
                line: None,
                key: Some(p.key.clone()),
            },
            DpError::Memory(m) => Self::from(m),
            other => Self::Strategy(other.to_string()),
        }
    }
}

impl From<MemoryError> for Failure {
    fn from(e: MemoryError) -> Self {
        Self::input(e)
    }
}

impl From<NpzError> for Failure {
    fn from(e: NpzError) -> Self {
        Self::Input {
            message: e.to_string(),
            file: Some(e.path.clone()),
            line: None,
            key: None,
        }
    }
}

impl From<MatrixError> for Failure {
    fn from(e: MatrixError) -> Self {
        match e {
            MatrixError::Vehicle(v) => Self::from(v),
            MatrixError::Cycle(c) => Self::from(c),
            MatrixError::Strategy(s) => Self::from(s),
            other => Self::input(other),
        }
    }
}

impl From<SweepError> for Failure {
    fn from(e: SweepError) -> Self {
        match &e {
            SweepError::Spec {
                source_name,
                line,
                key,
                ..
            } => Self::located(&e, source_name, *line, key.clone()),
            SweepError::Results { .. } => Self::Write(e.to_string()),
            SweepError::Stopped { .. } => Self::Stopped,
            SweepError::Internal(m) => Self::Internal(m.clone()),
            SweepError::Input(_) | SweepError::Shard(_) | SweepError::Exists(_) => Self::input(&e),
        }
    }
}

impl From<Stopped> for Failure {
    fn from(_: Stopped) -> Self {
        Self::Stopped
    }
}

impl From<Failure> for PyErr {
    fn from(f: Failure) -> Self {
        Python::attach(|py| raise(py, f).unwrap_or_else(|e| e))
    }
}

/// The exception of `hevopt.errors` for `f`.
fn raise(py: Python<'_>, f: Failure) -> PyResult<PyErr> {
    let errors = py.import("hevopt.errors")?;
    let kwargs = PyDict::new(py);
    let (class, message) = match f {
        Failure::Input {
            message,
            file,
            line,
            key,
        } => {
            kwargs.set_item("file", file)?;
            kwargs.set_item("line", line)?;
            kwargs.set_item("key", key)?;
            ("InputError", message)
        }
        Failure::Infeasible { message, steps } => {
            let rows = steps
                .iter()
                .map(|s| {
                    let d = PyDict::new(py);
                    d.set_item("step", s.step)?;
                    d.set_item("time_s", s.time_s)?;
                    d.set_item("speed_mps", s.speed_mps)?;
                    d.set_item("wheel_torque_nm", s.wheel_torque_nm)?;
                    d.set_item("max_wheel_torque_nm", s.max_wheel_torque_nm)?;
                    d.set_item("reason", &s.reason)?;
                    Ok(d)
                })
                .collect::<PyResult<Vec<_>>>()?;
            kwargs.set_item("steps", rows)?;
            ("InfeasibleError", message)
        }
        Failure::Strategy(message) => ("StrategyError", message),
        Failure::Write(message) => {
            return Ok(pyo3::exceptions::PyOSError::new_err(message));
        }
        Failure::Internal(message) => (
            "HevoptError",
            format!("internal error (please report): {message}"),
        ),
        Failure::Stopped => {
            return Ok(pyo3::exceptions::PyKeyboardInterrupt::new_err(
                "stopped between runs",
            ));
        }
    };
    let exception = errors.getattr(class)?.call((message,), Some(&kwargs))?;
    Ok(PyErr::from_value(exception))
}
