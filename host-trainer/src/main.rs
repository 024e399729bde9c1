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
