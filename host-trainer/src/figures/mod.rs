//! `sixdma figures`: the paper's Section V (Figs. 5–10, Table III) and our additions, as a
//! list of independent, idempotent jobs plus a render step, for any scenario.
//!
//! - [`plan`]: which jobs a configuration needs ([`plan::Plan`]), written as `DIR/jobs.txt`
//!   (one shell command per line), `DIR/jobs.deps` (ordering for schedulers) and
//!   `DIR/plan.json` (what `render` and `check` expect, and the base scenario the jobs read);
//! - [`jobs`]: one job ([`jobs::run_job`]: train + export + evaluate, a baseline, latency,
//!   trajectory, the imperfect-information sweep); a job whose `DIR/jobs/ID/done.json` exists
//!   is skipped, a training job resumes its checkpoint; [`outputs`]: what the jobs write;
//! - [`render`]: CSVs ([`tables`]), PNG/SVG figures and `RESULTS.md` ([`results_md`]) from the
//!   jobs' outputs, the files named in [`manifest`];
//! - [`check`]: every expected file exists and every CSV parses.
//!
//! A job id encodes everything that decides its result beside the base scenario, which
//! `DIR/plan.json` holds: one output folder per scenario.
//!
//! The top layer: imports every other part of the crate; nothing imports it but `main.rs`.
//! Inside, each file imports only those before it: `plan` < `outputs` < `jobs`, and
//! `outputs` < `tables` < `results_md` < `render`; `manifest` imports none of them, `check`
//! reads `plan`, `tables` and `manifest`. Nothing imports `jobs`, `render` or `check`.

pub mod check;
pub mod jobs;
pub mod manifest;
pub mod outputs;
pub mod plan;
pub mod render;
pub mod results_md;
pub mod tables;
