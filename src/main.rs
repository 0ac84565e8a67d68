//! The `hevopt` command line: a thin layer over the library.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use hevopt::Threads;

mod cli;

/// hevopt: energy management of hybrid-electric vehicles.
#[derive(Parser)]
#[command(name = "hevopt", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the built-in driving cycles with their statistics.
    Cycles {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Statistics and vehicle energy analysis (seed §2.3) of one cycle.
    Cycle {
        /// A built-in cycle name (see `hevopt cycles`) or a path to a CSV file.
        cycle: String,
        /// A vehicle preset name (see `hevopt vehicles`) or a path to a TOML file.
        #[arg(long, default_value = "compact")]
        vehicle: String,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// List the vehicle presets.
    Vehicles,
    /// Design-space sweep: variants of a vehicle (dotted keys along axes) × cycles × strategies,
    /// rows appended as they finish (spec format: docs/sweeps.md).
    Sweep(SweepArgs),
    /// Plan a cycle with a strategy and measure the plan by the plant replay.
    Run {
        /// A vehicle preset name or a path to a TOML file.
        #[arg(long)]
        vehicle: String,
        /// A built-in cycle name or a path to a CSV file.
        #[arg(long)]
        cycle: String,
        /// A strategy preset (ool, thermostat, ecms, aecms, pmp, dp, convex) or a path to a TOML file;
        /// vehicles without a battery use gear_only.
        #[arg(long, default_value = "ecms")]
        strategy: String,
        /// Initial SOC (default: the middle of the vehicle's window); the target is the same.
        #[arg(long)]
        soc0: Option<f64>,
        /// Print JSON instead of a summary.
        #[arg(long)]
        json: bool,
        /// Write the trajectory CSV and the JSON into this folder.
        #[arg(long)]
        out: Option<std::path::PathBuf>,
        /// Threads for the stage table and DP (0: all cores); results do not depend on it.
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Memory one allocation (stage table, DP cost-to-go) may use, e.g. 4G
        /// (default: half the machine's memory or of `ulimit -v`).
        #[arg(long, value_parser = hevopt::memory::parse_bytes)]
        max_memory: Option<u64>,
    },
    /// The optimal benchmark: every vehicle × cycle × strategy, with the gap to
    /// the DP optimum and the fuel saved against the conventional baseline.
    Bench {
        /// Vehicle presets or TOML files, comma-separated (default: the hybrid
        /// presets and the conventional baseline `mazda3`).
        #[arg(long, value_delimiter = ',')]
        vehicles: Option<Vec<String>>,
        /// Cycles or CSV files, comma-separated (default: every standard cycle).
        #[arg(long, value_delimiter = ',')]
        cycles: Option<Vec<String>>,
        /// Strategy presets or TOML files, comma-separated (default: every preset).
        #[arg(long, value_delimiter = ',')]
        strategies: Option<Vec<String>>,
        /// Table format on stdout.
        #[arg(long, value_enum, default_value = "md")]
        format: Format,
        /// Write results.{json,csv,md}, one trajectory CSV per run and the SVG
        /// charts into this folder (rewritten as each run finishes).
        #[arg(long)]
        out: Option<std::path::PathBuf>,
        /// Threads (0: all cores); the results do not depend on it.
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// No progress bar and no summary line on stderr.
        #[arg(long)]
        quiet: bool,
    },
    /// Reproduce the EPA tests (FTP-75 with its cold start and bags, HWFET, US06)
    /// on the validated presets and compare with EPA's measurements of their test vehicles.
    Validate {
        /// Presets to validate, comma-separated (default: every validated preset).
        #[arg(long, value_delimiter = ',')]
        vehicles: Option<Vec<String>>,
        /// Table format on stdout.
        #[arg(long, value_enum, default_value = "md")]
        format: Format,
        /// Write validation.{json,csv,md}, the chart validation.svg and the energy
        /// audits validation_audit.svg into this folder.
        #[arg(long)]
        out: Option<std::path::PathBuf>,
        /// Threads (0: all cores); the results do not depend on it.
        #[arg(long, default_value_t = 0)]
        threads: usize,
    },
    /// Export a problem (the one-state DP problem as NumPy .npz).
    Problem {
        #[command(subcommand)]
        action: ProblemAction,
    },
    /// Solve a DP problem file (.npz, as `problem export` writes it).
    Dp {
        /// The problem file.
        #[arg(long)]
        problem: std::path::PathBuf,
        /// SOC grid points over the window.
        #[arg(long, default_value_t = 1001)]
        soc_points: usize,
        /// Threads (0: all cores); the result does not depend on it.
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Print JSON (with the control sequence).
        #[arg(long)]
        json: bool,
        /// Also write the cost-to-go map and the policy (.npz) on the grid
        /// of --soc-points SOCs.
        #[arg(long)]
        cost_to_go: Option<std::path::PathBuf>,
        /// Memory one allocation (stage table, DP cost-to-go) may use, e.g. 4G
        /// (default: half the machine's memory or of `ulimit -v`).
        #[arg(long, value_parser = hevopt::memory::parse_bytes)]
        max_memory: Option<u64>,
    },
    /// Simulate a vehicle on a cycle with the default control rule.
    Simulate {
        /// A vehicle preset name or a path to a TOML file.
        #[arg(long)]
        vehicle: String,
        /// A built-in cycle name or a path to a CSV file.
        #[arg(long)]
        cycle: String,
        /// backward (follow the cycle exactly), forward (driver model), or backward-forward.
        #[arg(long, value_enum, default_value = "backward")]
        mode: Mode,
        /// Print JSON instead of a summary.
        #[arg(long)]
        json: bool,
        /// Write the trajectory CSV (and the JSON) into this folder.
        #[arg(long)]
        out: Option<std::path::PathBuf>,
    },
    /// Battery sizing with the convex program: the pack size that minimises
    /// fuel cost over a distance plus battery cost (modes from DP).
    Size {
        /// A vehicle preset name or a path to a TOML file.
        #[arg(long)]
        vehicle: String,
        /// A built-in cycle name or a path to a CSV file.
        #[arg(long)]
        cycle: String,
        /// Battery price [EUR/kWh].
        #[arg(long, allow_negative_numbers = true)]
        battery_cost: f64,
        /// Fuel price [EUR/L] (an assumption: set yours).
        #[arg(long, default_value_t = 1.80, allow_negative_numbers = true)]
        fuel_price: f64,
        /// Distance the battery serves, the cycle repeated [km] (an assumption: set yours).
        #[arg(long, default_value_t = 150_000.0, allow_negative_numbers = true)]
        distance_km: f64,
        /// Smallest and largest pack scale (strings in parallel relative to the preset).
        #[arg(long, num_args = 2, value_names = ["LOW", "HIGH"], default_values_t = [0.25, 8.0])]
        scale_range: Vec<f64>,
        /// Threads (0: all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Acceleration test: 0–100 and 80–120 km/h, top speed, gradeability.
    Accel {
        /// A vehicle preset name or a path to a TOML file.
        #[arg(long)]
        vehicle: String,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Show or export a vehicle definition.
    Vehicle {
        #[command(subcommand)]
        action: VehicleAction,
    },
}

/// `hevopt sweep`'s arguments.
#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
struct SweepArgs {
    #[command(subcommand)]
    action: Option<SweepAction>,
    /// The sweep spec (TOML).
    spec: Option<std::path::PathBuf>,
    /// The results directory (sweep.json, rows.jsonl, rows.csv).
    #[arg(long)]
    out: Option<std::path::PathBuf>,
    /// Threads (0: all cores); the rows do not depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Run shard I of N of the designs (every N-th, from the I-th), e.g. for a job array.
    #[arg(long, value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
    /// Continue a killed sweep in the same directory: what is done is skipped.
    #[arg(long)]
    resume: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(Subcommand)]
enum SweepAction {
    /// Join the result directories of a sweep's shards (every shard once, each complete).
    Merge {
        /// The shard directories.
        #[arg(required = true)]
        dirs: Vec<std::path::PathBuf>,
        /// The directory for the merged results.
        #[arg(long)]
        out: std::path::PathBuf,
    },
}

/// `I/N` with 1 ≤ I ≤ N.
fn parse_shard(text: &str) -> Result<(usize, usize), String> {
    let (i, n) = text
        .split_once('/')
        .ok_or_else(|| format!("expected I/N, found `{text}`"))?;
    let (i, n) = (i.trim().parse::<usize>(), n.trim().parse::<usize>());
    match (i, n) {
        (Ok(i), Ok(n)) if 1 <= i && i <= n => Ok((i, n)),
        _ => Err(format!("expected I/N with 1 ≤ I ≤ N, found `{text}`")),
    }
}

#[derive(Subcommand)]
enum ProblemAction {
    /// Write the embedded one-state DP problem of a vehicle and cycle (arrays in docs/formats.md).
    Export {
        /// A vehicle preset name or a path to a TOML file.
        #[arg(long)]
        vehicle: String,
        /// A built-in cycle name or a path to a CSV file.
        #[arg(long)]
        cycle: String,
        /// Torque-split levels of a parallel hybrid.
        #[arg(long)]
        split_levels: Option<usize>,
        /// Engine power levels of series and power-split hybrids.
        #[arg(long)]
        power_levels: Option<usize>,
        /// The gear: by the shift schedule, or a control.
        #[arg(long, value_enum, default_value = "schedule")]
        gear: Gear,
        /// Initial SOC (default: the middle of the window); the target is the same.
        #[arg(long)]
        soc0: Option<f64>,
        /// The .npz file to write.
        #[arg(long)]
        out: std::path::PathBuf,
        /// Memory one allocation (stage table, DP cost-to-go) may use, e.g. 4G
        /// (default: half the machine's memory or of `ulimit -v`).
        #[arg(long, value_parser = hevopt::memory::parse_bytes)]
        max_memory: Option<u64>,
    },
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum Gear {
    Schedule,
    Control,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum Format {
    Md,
    Csv,
    Json,
}

impl From<Format> for cli::TableFormat {
    fn from(f: Format) -> Self {
        match f {
            Format::Md => cli::TableFormat::Markdown,
            Format::Csv => cli::TableFormat::Csv,
            Format::Json => cli::TableFormat::Json,
        }
    }
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum Mode {
    Backward,
    Forward,
    BackwardForward,
}

#[derive(Subcommand)]
enum VehicleAction {
    /// Print the full resolved definition of a preset or file.
    Show {
        /// A vehicle preset name or a path to a TOML file.
        vehicle: String,
        /// Print JSON (every parameter and map) instead of a summary.
        #[arg(long)]
        json: bool,
    },
    /// Write a preset's TOML (with its sources) to a file to edit.
    Export {
        /// A vehicle preset name (or a file to copy after validating it).
        vehicle: String,
        /// The file to write.
        #[arg(long)]
        out: std::path::PathBuf,
        /// Overwrite an existing file.
        #[arg(long)]
        force: bool,
    },
}

fn main() -> ExitCode {
    match execute(Cli::parse().command) {
        Ok(text) => {
            print!("{text}");
            ExitCode::SUCCESS
        }
        Err(error) => {
            eprintln!("Error: {error:#}");
            ExitCode::from(error.exit_code())
        }
    }
}

/// Runs one command: its report, or the error to print.
fn execute(command: Command) -> Result<String, cli::Failure> {
    match command {
        Command::Cycles { json } => cli::cycles(json),
        Command::Cycle {
            cycle,
            vehicle,
            json,
        } => cli::cycle(&cycle, &vehicle, json),
        Command::Vehicles => cli::vehicles(),
        Command::Sweep(args) => sweep_command(args),
        Command::Simulate {
            vehicle,
            cycle,
            mode,
            json,
            out,
        } => cli::simulate(&vehicle, &cycle, mode.into(), json, out.as_deref()),
        Command::Accel { vehicle, json } => cli::accel(&vehicle, json),
        Command::Size {
            vehicle,
            cycle,
            battery_cost,
            fuel_price,
            distance_km,
            scale_range,
            threads,
            json,
        } => {
            let costs = sizing_costs(battery_cost, fuel_price, distance_km, scale_range);
            Threads::from_count(threads).install(|| cli::size(&vehicle, &cycle, costs, json))
        }
        Command::Run {
            vehicle,
            cycle,
            strategy,
            soc0,
            json,
            out,
            threads,
            max_memory,
        } => Threads::from_count(threads).install(|| {
            cli::run(
                &vehicle,
                &cycle,
                &strategy,
                soc0,
                json,
                out.as_deref(),
                max_memory,
            )
        }),
        Command::Bench {
            vehicles,
            cycles,
            strategies,
            format,
            out,
            threads,
            quiet,
        } => {
            let defaults = hevopt::benchmark::MatrixSpec::default();
            let spec = hevopt::benchmark::MatrixSpec {
                vehicles: vehicles.unwrap_or(defaults.vehicles),
                cycles: cycles.unwrap_or(defaults.cycles),
                strategies: strategies.unwrap_or(defaults.strategies),
                options: defaults.options,
            };
            let format = format.into();
            Threads::from_count(threads)
                .install(|| cli::bench(&spec, format, out.as_deref(), quiet))
        }
        Command::Validate {
            vehicles,
            format,
            out,
            threads,
        } => {
            let format = cli::TableFormat::from(format);
            Threads::from_count(threads)
                .install(|| cli::validate(&vehicles.unwrap_or_default(), format, out.as_deref()))
        }
        Command::Problem {
            action:
                ProblemAction::Export {
                    vehicle,
                    cycle,
                    split_levels,
                    power_levels,
                    gear,
                    soc0,
                    out,
                    max_memory,
                },
        } => {
            let options = problem_options(split_levels, power_levels, gear, soc0, max_memory);
            cli::problem_export(&vehicle, &cycle, options, &out)
        }
        Command::Dp {
            problem,
            soc_points,
            threads,
            json,
            cost_to_go,
            max_memory,
        } => Threads::from_count(threads).install(|| {
            cli::dp_file(
                &problem,
                soc_points,
                json,
                cost_to_go.as_deref(),
                max_memory,
            )
        }),
        Command::Vehicle { action } => match action {
            VehicleAction::Show { vehicle, json } => cli::vehicle_show(&vehicle, json),
            VehicleAction::Export {
                vehicle,
                out,
                force,
            } => cli::vehicle_export(&vehicle, &out, force),
        },
    }
}

/// `hevopt sweep` and `hevopt sweep merge`.
fn sweep_command(args: SweepArgs) -> Result<String, cli::Failure> {
    match args.action {
        Some(SweepAction::Merge { dirs, out }) => cli::sweep_merge(&dirs, &out),
        None => {
            let options = hevopt::sweep::RunOptions {
                shard: args.shard.unwrap_or((1, 1)),
                resume: args.resume,
            };
            Threads::from_count(args.threads).install(|| {
                cli::sweep(
                    args.spec.as_deref(),
                    args.out.as_deref(),
                    options,
                    args.quiet,
                )
            })
        }
    }
}

/// What `size` weighs: battery and fuel prices over a distance.
fn sizing_costs(
    battery_eur_per_kwh: f64,
    fuel_eur_per_l: f64,
    distance_km: f64,
    scale_range: Vec<f64>,
) -> hevopt::strategy::convex::SizingCosts {
    hevopt::strategy::convex::SizingCosts {
        battery_eur_per_kwh,
        fuel_eur_per_l,
        distance_km,
        scale_range: (scale_range[0], scale_range[1]),
    }
}

/// The export's options: the defaults with what the command line sets.
fn problem_options(
    split_levels: Option<usize>,
    power_levels: Option<usize>,
    gear: Gear,
    soc0: Option<f64>,
    max_memory: Option<u64>,
) -> hevopt::strategy::ProblemOptions {
    let mut options = hevopt::strategy::ProblemOptions {
        soc_initial: soc0,
        max_memory_bytes: max_memory,
        ..Default::default()
    };
    let c = &mut options.controls;
    c.split_levels = split_levels.unwrap_or(c.split_levels);
    c.power_levels = power_levels.unwrap_or(c.power_levels);
    c.gear = gear.into();
    options
}

impl From<Mode> for hevopt::sim::SimulationMode {
    fn from(mode: Mode) -> Self {
        match mode {
            Mode::Backward => Self::Backward,
            Mode::Forward => Self::Forward,
            Mode::BackwardForward => Self::BackwardForward,
        }
    }
}

impl From<Gear> for hevopt::powertrain::GearChoice {
    fn from(gear: Gear) -> Self {
        match gear {
            Gear::Schedule => Self::Schedule,
            Gear::Control => Self::Control,
        }
    }
}
