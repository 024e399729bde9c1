//! `sixdma`: the host command of the 6DMA-ISAC controller.

use std::io::Read;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "sixdma", version, about = "6DMA-enabled ISAC controller: evaluate, train, export")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Evaluate one configuration: SINR, rates, sensing SNR, power, geometry (JSON out).
    ///
    /// The input format is documented in docs/channel-json.md.
    Channel {
        /// State JSON file, or `-` for standard input.
        #[arg(long, short)]
        input: PathBuf,
    },
    /// Optimise one slot's beams: maximum sum rate with total power ≤ p_max_w and mean
    /// sensing SNR ≥ gamma_min_db (JSON out: the `channel` report, the beams, `feasible`).
    ///
    /// Reads the `channel` input plus the keys `p_max_w` (W) and `gamma_min_db`; any
    /// `beamforming` key is ignored. Infeasible targets give the beams closest to Γ_min.
    Beams {
        /// State JSON file, or `-` for standard input.
        #[arg(long, short)]
        input: PathBuf,
    },
    /// Run a non-learning baseline for seeded episodes and print its metrics (JSON lines).
    Baseline {
        /// Which baseline.
        #[arg(long, value_enum)]
        policy: sixdma_host::baselines::Policy,
        /// Which 6DMA restriction (Section V schemes).
        #[arg(long, value_enum, default_value = "proposed")]
        scheme: sixdma_host::baselines::SchemeArg,
        /// Scenario TOML [default: the shipped scenarios/default.toml].
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Episodes to play; episode i uses seed `seed + i`.
        #[arg(long, default_value_t = 1)]
        episodes: u64,
        /// First environment seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Scenario files: feasibility of the sensing constraint.
    Scenario {
        #[command(subcommand)]
        action: ScenarioCommand,
    },
}

#[derive(Subcommand)]
enum ScenarioCommand {
    /// Feasibility report: per target the best sensing SNR at full power from the rest pose,
    /// whether Γ_min can be met, and whether communication-only beams would violate it.
    Check {
        /// Scenario TOML [default: the shipped scenarios/default.toml].
        file: Option<PathBuf>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Print the shipped default scenario (TOML, with the reason for every value).
    Default,
}

/// Exit status for malformed input.
const EXIT_BAD_INPUT: u8 = 2;

fn read_input(path: &PathBuf) -> Result<String, String> {
    if path.as_os_str() == "-" {
        let mut text = String::new();
        std::io::stdin().read_to_string(&mut text).map_err(|e| format!("cannot read standard input: {e}"))?;
        Ok(text)
    } else {
        std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Channel { input } => read_input(input)
            .and_then(|text| sixdma_host::state::channel_command(&text))
            .and_then(|report| serde_json::to_string_pretty(&report).map_err(|e| e.to_string())),
        Command::Beams { input } => read_input(input)
            .and_then(|text| sixdma_host::beams::beams_command(&text))
            .and_then(|report| serde_json::to_string_pretty(&report).map_err(|e| e.to_string())),
        Command::Scenario { action: ScenarioCommand::Check { file, json } } => {
            sixdma_host::scenario_file::load(file.as_deref()).and_then(|(_, scenario)| {
                let report = sixdma_host::feasibility::check(&scenario)?;
                if *json {
                    serde_json::to_string_pretty(&report).map_err(|e| e.to_string())
                } else {
                    Ok(sixdma_host::feasibility::render(&report).trim_end().to_string())
                }
            })
        }
        Command::Baseline { policy, scheme, scenario, episodes, seed } => {
            sixdma_host::scenario_file::load(scenario.as_deref()).and_then(|(_, s)| {
                let mut lines = Vec::new();
                for i in 0..*episodes {
                    let summary = sixdma_host::baselines::run_episode(s, (*scheme).into(), *policy, seed + i)?;
                    lines.push(serde_json::to_string(&summary).map_err(|e| e.to_string())?);
                }
                Ok(lines.join("\n"))
            })
        }
        Command::Scenario { action: ScenarioCommand::Default } => {
            Ok(sixdma_host::scenario_file::DEFAULT_TOML.trim_end().to_string())
        }
    };
    match result {
        Ok(json) => {
            println!("{json}");
            ExitCode::SUCCESS
        }
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}
