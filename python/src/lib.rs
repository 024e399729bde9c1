//! `sixdma._core`: the 6DMA-ISAC core for Python. The Python package (`sixdma/`) wraps it in
//! PettingZoo / Gymnasium classes; everything that computes is here, in the core's own code:
//! `Env::act_sixdma` / `Env::step` for the MDP, `sixdma_host::slot::{state, beams}` for the
//! calculators, `sim::run_slot` for the flashed controller.
//!
//! The hot path moves flat `float32` / `float64` buffers (the buffer protocol, no per-element
//! conversion): actions in, observations and a per-slot record out. The layouts are exported
//! (`ACTION_LAYOUT`, `OBSERVATION_LAYOUT`, `RECORD_LAYOUT`) so the Python side never repeats a
//! width.

use pyo3::buffer::PyBuffer;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use sixdma_core::blob::Scheme;
use sixdma_core::channel::{ElementPattern, DISTANCE_M_MIN};
use sixdma_core::constraints::ConstraintKind;
use sixdma_core::controller::{scheme_name, Controller, ControllerState, InferenceMode, NoHooks};
use sixdma_core::sim::{run_slot, RunSummary, SlotRecord, TraceWriter};
use sixdma_core::env::{Env, EnvError, EpisodeMetrics, Layer2Action, SixDmaOutcome, SlotOutcome, CSI_REFERENCE_DISTANCE_M};
use sixdma_core::scenario::{Scenario, ACT_BEAM, ACT_SIXDMA, ACT_UAV, ANTENNAS, OBS_BEAM, OBS_SIXDMA, OBS_UAV, TARGETS, UAVS};
use sixdma_core::Vec3;
use sixdma_host::scenario::file::{self as scenario_file, ScenarioFile};

/// All actions of one slot: `uav_0 … uav_{M-1}`, `beam`, `sixdma`.
const ACT_TOTAL: usize = UAVS * ACT_UAV + ACT_BEAM + ACT_SIXDMA;
/// All observations of one slot, in the same agent order.
const OBS_TOTAL: usize = UAVS * OBS_UAV + OBS_BEAM + OBS_SIXDMA;
const ACT_BEAM_AT: usize = UAVS * ACT_UAV;
const ACT_SIXDMA_AT: usize = ACT_BEAM_AT + ACT_BEAM;
const OBS_BEAM_AT: usize = UAVS * OBS_UAV;
const OBS_SIXDMA_AT: usize = OBS_BEAM_AT + OBS_BEAM;

/// The per-slot record (float64): name, width. Rewards and metrics are the core's f32 values,
/// widened exactly.
const RECORD_FIELDS: &[(&str, usize)] = &[
    ("reward_uav", UAVS),
    ("reward_beam", 1),
    ("reward_sixdma", 1),
    ("sixdma_reward_paid", 1),
    ("sum_rate_bps_hz", 1),
    ("rate_bps_hz", UAVS),
    ("sinr", UAVS),
    ("sensing_snr", TARGETS),
    ("sensing_snr_mean", 1),
    ("tx_power_w", 1),
    ("hard_violations", 1),
    ("violations", ConstraintKind::COUNT),
    ("shield_interventions", 1),
    ("shield_uav", 1),
    ("shield_beam", 1),
    ("shield_sixdma", 1),
    ("sixdma_acted", 1),
    ("blocking_proposed", 1),
    ("collision_proposed", UAVS),
    ("slot", 1),
    ("done", 1),
    ("sixdma_due", 1),
    ("sensing_guarded", 1),
];

const fn record_len() -> usize {
    let mut n = 0;
    let mut i = 0;
    while i < RECORD_FIELDS.len() {
        n += RECORD_FIELDS[i].1;
        i += 1;
    }
    n
}
const REC: usize = record_len();

fn at(name: &str) -> usize {
    let mut n = 0;
    for (k, w) in RECORD_FIELDS {
        if *k == name {
            return n;
        }
        n += w;
    }
    unreachable!("record field {name}")
}

/// A Rust error message → `TypeError` for a wrong type (serde's "invalid type"), else `ValueError`.
fn py_err(msg: String) -> PyErr {
    if msg.contains("invalid type") { PyTypeError::new_err(msg) } else { PyValueError::new_err(msg) }
}

fn env_err(e: EnvError) -> PyErr {
    match e {
        EnvError::Done => PyValueError::new_err("the episode has ended: call reset()"),
        EnvError::NotSixDmaSlot => PyValueError::new_err("the 6DMA agent is not due at this slot"),
    }
}

fn parse_scheme(name: &str) -> PyResult<Scheme> {
    firmware_sim::parse_scheme(&name.replace('_', "-")).ok_or_else(|| {
        PyValueError::new_err(format!(
            "`scheme` must be one of \"proposed\", \"td3\", \"rotation-only\", \"circular-only\", \"fpa\" (got {name:?})"
        ))
    })
}

/// `kind`: "default" (scenarios/default.toml, compiled in), "paper" (the core's
/// `Scenario::paper_default`), "toml" (TOML text), "json" (the TOML's tables as JSON). The
/// scenario, and the file it came from (none for "paper"), parsed once.
fn scenario_from(kind: &str, text: &str) -> Result<(Scenario, Option<ScenarioFile>), String> {
    let file = match kind {
        "default" => ScenarioFile::default_file(),
        "paper" => {
            let s = Scenario::paper_default();
            s.validate().map_err(|e| format!("invalid scenario: {e}"))?;
            return Ok((s, None));
        }
        "toml" => ScenarioFile::parse(text)?,
        "json" => {
            let de = &mut serde_json::Deserializer::from_str(text);
            let file: ScenarioFile = serde_path_to_error::deserialize(de).map_err(|e| {
                let path = e.path().to_string();
                if path == "." { format!("invalid scenario: {}", e.inner()) } else { format!("invalid scenario at `{path}`: {}", e.inner()) }
            })?;
            file.validated()?
        }
        other => return Err(format!("unknown scenario kind {other:?}")),
    };
    Ok((file.to_scenario()?, Some(file)))
}

fn read_f32<const K: usize>(py: Python<'_>, obj: &Bound<'_, PyAny>, what: &str) -> PyResult<[f32; K]> {
    let buf = PyBuffer::<f32>::get(obj).map_err(|e| PyTypeError::new_err(format!("`{what}` must be a float32 buffer: {e}")))?;
    if buf.item_count() != K {
        return Err(PyValueError::new_err(format!("`{what}` has {} values, expected {K}", buf.item_count())));
    }
    let mut out = [0.0f32; K];
    buf.copy_to_slice(py, &mut out)?;
    Ok(out)
}

fn write_buf<T: pyo3::buffer::Element + Copy>(py: Python<'_>, obj: &Bound<'_, PyAny>, src: &[T], what: &str) -> PyResult<()> {
    let buf = PyBuffer::<T>::get(obj).map_err(|e| PyTypeError::new_err(format!("`{what}`: {e}")))?;
    if buf.item_count() != src.len() {
        return Err(PyValueError::new_err(format!("`{what}` has {} values, expected {}", buf.item_count(), src.len())));
    }
    buf.copy_from_slice(py, src)
}

type UavChannels = [[sixdma_core::C32; ANTENNAS]; UAVS];

/// Writes every observation; returns the UAV channels it computed them from.
fn observe_all(env: &Env, out: &mut [f32]) -> UavChannels {
    let (hu, ht) = env.channels();
    let o = env.observe_with_channels(&hu, &ht);
    for m in 0..UAVS {
        out[m * OBS_UAV..(m + 1) * OBS_UAV].copy_from_slice(&o.uav[m]);
    }
    out[OBS_BEAM_AT..OBS_SIXDMA_AT].copy_from_slice(&o.beam);
    out[OBS_SIXDMA_AT..OBS_TOTAL].copy_from_slice(&env.observe_sixdma());
    hu
}

fn layer2(a: &[f32; ACT_TOTAL]) -> Layer2Action {
    Layer2Action {
        uav: core::array::from_fn(|m| core::array::from_fn(|i| a[m * ACT_UAV + i])),
        beam: core::array::from_fn(|i| a[ACT_BEAM_AT + i]),
    }
}

fn sixdma_action(a: &[f32; ACT_TOTAL]) -> [f32; ACT_SIXDMA] {
    core::array::from_fn(|i| a[ACT_SIXDMA_AT + i])
}

/// Fills the record from what the core returned for one slot.
fn fill_record(rec: &mut [f64; REC], env: &Env, before: &EpisodeMetrics, out: &SlotOutcome, six: Option<&SixDmaOutcome>, guarded: bool) {
    rec.fill(0.0);
    let put = |rec: &mut [f64; REC], name: &str, values: &[f64]| {
        let i = at(name);
        rec[i..i + values.len()].copy_from_slice(values);
    };
    let f = |x: &[f32]| x.iter().map(|v| *v as f64).collect::<Vec<f64>>();
    put(rec, "reward_uav", &f(&out.reward_uav));
    put(rec, "reward_beam", &[out.reward_beam as f64]);
    put(rec, "reward_sixdma", &[out.reward_sixdma.unwrap_or(0.0) as f64]);
    put(rec, "sixdma_reward_paid", &[out.reward_sixdma.is_some() as u8 as f64]);
    let m = &out.metrics;
    put(rec, "sum_rate_bps_hz", &[m.sum_rate_bps_hz as f64]);
    put(rec, "rate_bps_hz", &f(&m.rate_bps_hz));
    put(rec, "sinr", &f(&m.sinr));
    put(rec, "sensing_snr", &f(&m.sensing_snr));
    put(rec, "sensing_snr_mean", &[m.sensing_snr_mean as f64]);
    put(rec, "tx_power_w", &[m.tx_power_w as f64]);
    put(rec, "hard_violations", &[out.hard_violations as f64]);
    let after = env.metrics();
    let v: Vec<f64> = (0..ConstraintKind::COUNT).map(|k| after.violations[k].wrapping_sub(before.violations[k]) as f64).collect();
    put(rec, "violations", &v);
    put(rec, "shield_interventions", &[after.shield_interventions.wrapping_sub(before.shield_interventions) as f64]);
    put(rec, "shield_uav", &[out.shield_uav.0 as f64]);
    put(rec, "shield_beam", &[out.shield_beam.0 as f64]);
    put(rec, "shield_sixdma", &[six.map(|s| s.shield.0 as f64).unwrap_or(0.0)]);
    put(rec, "sixdma_acted", &[six.is_some() as u8 as f64]);
    put(rec, "blocking_proposed", &[six.map(|s| s.blocking_proposed as u8 as f64).unwrap_or(0.0)]);
    let c: Vec<f64> = out.collision_proposed.iter().map(|c| *c as u8 as f64).collect();
    put(rec, "collision_proposed", &c);
    put(rec, "slot", &[out.slot as f64]);
    put(rec, "done", &[out.done as u8 as f64]);
    put(rec, "sixdma_due", &[env.sixdma_due() as u8 as f64]);
    put(rec, "sensing_guarded", &[guarded as u8 as f64]);
}

/// One slot as the parallel API maps it: if the 6DMA agent is due, `act_sixdma` with its
/// action first (ignored otherwise), then `step` with the layer-2 actions. `hu` is the UAV
/// channels of the current state when already computed (for the observation): `Env::step`
/// is `shield_layer2` (which computes exactly these) then `step_commanded`, so passing them
/// through `shield_layer2_with_channels` changes no bit; a 6DMA move invalidates them.
fn play_slot(env: &mut Env, a: &[f32; ACT_TOTAL], rec: &mut [f64; REC], hu: Option<&UavChannels>) -> Result<(), EnvError> {
    let before = *env.metrics();
    let six = if env.sixdma_due() { Some(env.act_sixdma(&sixdma_action(a))?) } else { None };
    let l2 = layer2(a);
    let command = match (hu, six) {
        (Some(hu), None) => env.shield_layer2_with_channels(&l2, hu),
        _ => env.shield_layer2(&l2),
    };
    let out = env.step_commanded(&command)?;
    fill_record(rec, env, &before, &out, six.as_ref(), false);
    Ok(())
}

/// The centralised reward of a record: 0 the sum of the six agents' rewards (in agent order,
/// f64), 1 r_beam, 2 R_total.
fn scalar_reward(rec: &[f64; REC], kind: u8) -> f64 {
    match kind {
        0 => rec[..UAVS + 2].iter().fold(0.0, |s, r| s + r),
        1 => rec[at("reward_beam")],
        _ => rec[at("sum_rate_bps_hz")],
    }
}

fn record_from_controller(rec: &mut [f64; REC], env: &Env, before: &EpisodeMetrics, r: &SlotRecord) {
    let six = r.sixdma.map(|s| SixDmaOutcome { pose: s.command.pose, blocking_proposed: s.command.blocking_proposed, shield: s.command.shield });
    let guarded = r.command.shield_beam.has(sixdma_core::shield::ShieldReport::SENSING_GUARDED);
    fill_record(rec, env, before, &r.outcome, six.as_ref(), guarded);
}

/// Distance from `p` to the box `[lo, hi]`.
fn box_distance(p: &Vec3, lo: &Vec3, hi: &Vec3) -> f32 {
    let q = Vec3::new(p.x.clamp(lo.x, hi.x), p.y.clamp(lo.y, hi.y), p.z.clamp(lo.z, hi.z));
    (p - q).norm()
}

/// Bounds of every observation entry, guaranteed by the core's model under its shield:
/// positions are exact (the flight area, the constants p_BS and p_m^end, t ∈ [0, 1]); a CSI
/// entry is bounded by `g_max · d_ref / d_low` with `d_low` the closest any surface centre the
/// rod can reach comes to the flight area (UAV rows) or to the target (target rows). On a
/// site (`draws=True`) the end points span the mission box and the targets the target zone.
fn observation_bounds(env: &Env, site: Option<&ScenarioFile>) -> (Vec<f32>, Vec<f32>) {
    let s = env.scenario();
    let corners = |b: &[[f64; 2]; 3]| {
        (Vec3::new(b[0][0] as f32, b[1][0] as f32, b[2][0] as f32), Vec3::new(b[0][1] as f32, b[1][1] as f32, b[2][1] as f32))
    };
    let dist = site.and_then(|f| f.distribution.as_ref());
    let missions = dist.map(|d| corners(&[d.missions.x_m, d.missions.y_m, d.missions.altitude_m]));
    let zone = dist.map(|d| corners(&[d.targets.x_m, d.targets.y_m, d.targets.altitude_m]));
    let area = &s.limits.flight_area;
    let (lo_p, hi_p) = (env.normalise_position(&area.min_m), env.normalise_position(&area.max_m));
    let bs = env.normalise_position(&s.bs_m);
    let mut lo = vec![0.0f32; OBS_TOTAL];
    let mut hi = vec![0.0f32; OBS_TOTAL];
    for m in 0..UAVS {
        let o = m * OBS_UAV;
        let (end_lo, end_hi) = match &missions {
            Some((a, b)) => (env.normalise_position(a), env.normalise_position(b)),
            None => (env.normalise_position(&s.uav_end_m[m]), env.normalise_position(&s.uav_end_m[m])),
        };
        for i in 0..3 {
            (lo[o + i], hi[o + i]) = (lo_p[i], hi_p[i]);
            (lo[o + 3 + i], hi[o + 3 + i]) = (bs[i], bs[i]);
            (lo[o + 6 + i], hi[o + 6 + i]) = (end_lo[i], end_hi[i]);
        }
        (lo[o + 9], hi[o + 9]) = (0.0, 1.0);
    }
    let g_max = match s.radio.pattern {
        ElementPattern::Isotropic => 1.0,
        ElementPattern::ThreeGpp => ElementPattern::ThreeGpp.field_gain(1.0),
    };
    let reach = &s.limits.reach;
    let bound = |d: f32| g_max * CSI_REFERENCE_DISTANCE_M / d.max(DISTANCE_M_MIN) * (1.0 + 1e-3);
    let d_uav = box_distance(&reach.pivot_m, &area.min_m, &area.max_m) - reach.length_m_max;
    for row in 0..UAVS + TARGETS {
        let d_target = match &zone {
            Some((a, b)) => box_distance(&reach.pivot_m, a, b),
            None if row >= UAVS => (s.targets_m[row - UAVS] - reach.pivot_m).norm(),
            None => 0.0,
        };
        let b = if row < UAVS { bound(d_uav) } else { bound(d_target - reach.length_m_max) };
        for i in 0..2 * ANTENNAS {
            lo[OBS_BEAM_AT + row * 2 * ANTENNAS + i] = -b;
            hi[OBS_BEAM_AT + row * 2 * ANTENNAS + i] = b;
        }
    }
    for i in 0..3 {
        (lo[OBS_SIXDMA_AT + i], hi[OBS_SIXDMA_AT + i]) = (bs[i], bs[i]);
    }
    for m in 0..UAVS {
        for i in 0..3 {
            (lo[OBS_SIXDMA_AT + 3 + 3 * m + i], hi[OBS_SIXDMA_AT + 3 + 3 * m + i]) = (lo_p[i], hi_p[i]);
        }
    }
    (lo, hi)
}

fn metrics_dict<'py>(py: Python<'py>, m: &EpisodeMetrics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("slots", m.slots)?;
    d.set_item("mean_sum_rate_bps_hz", m.mean_sum_rate_bps_hz() as f64)?;
    d.set_item("sum_rate_total", m.sum_rate_total as f64)?;
    d.set_item("mean_sensing_snr", m.mean_sensing_snr() as f64)?;
    d.set_item("sensing_snr_mean_min", m.sensing_snr_mean_min as f64)?;
    d.set_item("sensing_shortfall_slots", m.sensing_shortfall_slots)?;
    let v = PyDict::new(py);
    for k in ConstraintKind::ALL {
        v.set_item(k.name(), m.violations[k as usize])?;
    }
    d.set_item("violations", v)?;
    d.set_item("hard_violations", m.hard_violations())?;
    d.set_item("shield_interventions", m.shield_interventions)?;
    d.set_item("collision_proposals", m.collision_proposals)?;
    d.set_item("blocking_proposals", m.blocking_proposals)?;
    d.set_item("destination_misses", m.destination_misses)?;
    Ok(d)
}

/// The site whose `[distribution]` every reset draws from (`draws=True`): `file` as
/// [`scenario_from`] parsed it, which must be a scenario file with that table.
fn site_from(kind: &str, file: Option<ScenarioFile>) -> Result<ScenarioFile, String> {
    match file {
        None => Err(format!("`draws=True` needs a scenario file with a [distribution] table, not the {kind:?} scenario")),
        Some(f) if f.distribution.is_none() => {
            Err("`draws=True` needs a scenario with a [distribution] table (a site, docs/site.md); this one is a fixed instance".into())
        }
        Some(f) => Ok(f),
    }
}

/// The environment of `seed`'s episode: on a site, the instance drawn with that seed.
fn env_for(site: &Option<ScenarioFile>, env: &Env, seed: u64) -> Result<Option<Env>, String> {
    let Some(site) = site else { return Ok(None) };
    let scenario = sixdma_host::scenario::site::draw(site, seed)?.instance.to_scenario()?;
    Env::new(scenario, env.scheme()).map(Some).map_err(|e| format!("invalid scenario: {e}"))
}

/// One environment: the core's `Env` behind flat buffers.
#[pyclass(module = "sixdma._core")]
struct CoreEnv {
    env: Env,
    /// Each reset draws its instance from this site (`draws=True`).
    site: Option<ScenarioFile>,
    seed: u64,
    /// UAV channels of the current state, when the last observation computed them.
    hu: Option<UavChannels>,
    /// The controller's state when a `Controller` plays this environment (`run_slot`).
    state: ControllerState,
}

#[pymethods]
impl CoreEnv {
    #[new]
    #[pyo3(signature = (kind, text, scheme, draws = false))]
    fn new(kind: &str, text: &str, scheme: &str, draws: bool) -> PyResult<Self> {
        let scheme = parse_scheme(scheme)?;
        let (scenario, file) = scenario_from(kind, text).map_err(py_err)?;
        let site = if draws { Some(site_from(kind, file).map_err(py_err)?) } else { None };
        let env = Env::new(scenario, scheme).map_err(|e| PyValueError::new_err(format!("invalid scenario: {e}")))?;
        Ok(CoreEnv { env, site, seed: 0, hu: None, state: ControllerState::new() })
    }

    /// Resets with `seed` (on a site, into the instance drawn with `seed`) and writes the
    /// observations (float32, OBS_TOTAL) into `obs`.
    fn reset(&mut self, py: Python<'_>, seed: u64, obs: &Bound<'_, PyAny>) -> PyResult<()> {
        if let Some(env) = env_for(&self.site, &self.env, seed).map_err(py_err)? {
            self.env = env;
        }
        self.env.reset(seed);
        self.state = ControllerState::new();
        self.seed = seed;
        let mut o = [0.0f32; OBS_TOTAL];
        self.hu = Some(observe_all(&self.env, &mut o));
        write_buf(py, obs, &o, "obs")
    }

    /// Plays one slot with the flat actions; writes the next observations and the record.
    /// Returns (done, the centralised reward of kind `reward`: see `scalar_reward`).
    #[pyo3(signature = (action, obs, rec, reward = 0))]
    fn step(&mut self, py: Python<'_>, action: &Bound<'_, PyAny>, obs: &Bound<'_, PyAny>, rec: &Bound<'_, PyAny>, reward: u8) -> PyResult<(bool, f64)> {
        let a = read_f32::<ACT_TOTAL>(py, action, "action")?;
        let mut r = [0.0f64; REC];
        let hu = self.hu.take();
        play_slot(&mut self.env, &a, &mut r, hu.as_ref()).map_err(env_err)?;
        let mut o = [0.0f32; OBS_TOTAL];
        self.hu = Some(observe_all(&self.env, &mut o));
        write_buf(py, obs, &o, "obs")?;
        write_buf(py, rec, &r, "rec")?;
        Ok((self.env.done(), scalar_reward(&r, reward)))
    }

    fn observation_bounds(&self) -> (Vec<f32>, Vec<f32>) {
        observation_bounds(&self.env, self.site.as_ref())
    }

    fn episode_metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        metrics_dict(py, self.env.metrics())
    }

    /// UAV positions (m), surface centre (m) and rotation (rad), as flat lists.
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let p: Vec<[f32; 3]> = self.env.uav_positions_m().iter().map(|v| [v.x, v.y, v.z]).collect();
        d.set_item("uav_positions_m", p)?;
        let c = self.env.pose().center_m;
        d.set_item("surface_center_m", [c.x, c.y, c.z])?;
        d.set_item("surface_rotation_rad", self.env.pose().rotation_rad)?;
        let e: Vec<[f32; 3]> = self.env.scenario().uav_end_m.iter().map(|v| [v.x, v.y, v.z]).collect();
        d.set_item("uav_end_m", e)?;
        let t: Vec<[f32; 3]> = self.env.scenario().targets_m.iter().map(|v| [v.x, v.y, v.z]).collect();
        d.set_item("targets_m", t)?;
        Ok(d)
    }

    #[getter]
    fn trace_hash(&self) -> u64 {
        self.env.trace_hash()
    }
    #[getter]
    fn slot(&self) -> usize {
        self.env.slot()
    }
    #[getter]
    fn done(&self) -> bool {
        self.env.done()
    }
    #[getter]
    fn sixdma_due(&self) -> bool {
        self.env.sixdma_due()
    }
    /// The UAVs in the system in the next slot, bit m for UAV m (issue 23).
    #[getter]
    fn active_bits(&self) -> u8 {
        self.env.active().bits()
    }
    #[getter]
    fn slots(&self) -> usize {
        self.env.scenario().slots
    }
    #[getter]
    fn sixdma_period_slots(&self) -> usize {
        self.env.scenario().sixdma_period_slots
    }
    #[getter]
    fn scheme(&self) -> &'static str {
        scheme_name(self.env.scheme())
    }
    #[getter]
    fn seed(&self) -> u64 {
        self.seed
    }
}

/// `n` environments stepped in one call (Gymnasium's next-step autoreset: the step after an
/// episode ends resets that environment and ignores its action). Sub-environment `i` plays
/// its episode `e` with seed `seed + i + e·n`.
#[pyclass(module = "sixdma._core")]
struct CoreVecEnv {
    envs: Vec<Env>,
    /// Each reset draws its instance from this site (`draws=True`).
    site: Option<ScenarioFile>,
    hu: Vec<Option<UavChannels>>,
    seed: u64,
    episode: Vec<u64>,
    needs_reset: Vec<bool>,
}

impl CoreVecEnv {
    fn seed_of(&self, i: usize) -> u64 {
        self.seed.wrapping_add(i as u64).wrapping_add(self.episode[i].wrapping_mul(self.envs.len() as u64))
    }

    /// Resets sub-environment `i` with its seed (on a site, into that seed's draw).
    fn reset_one(&mut self, i: usize) -> PyResult<()> {
        let s = self.seed_of(i);
        if let Some(env) = env_for(&self.site, &self.envs[i], s).map_err(py_err)? {
            self.envs[i] = env;
        }
        self.envs[i].reset(s);
        Ok(())
    }
}

#[pymethods]
impl CoreVecEnv {
    #[new]
    #[pyo3(signature = (n, kind, text, scheme, draws = false))]
    fn new(n: usize, kind: &str, text: &str, scheme: &str, draws: bool) -> PyResult<Self> {
        if n == 0 {
            return Err(PyValueError::new_err("`num_envs` must be at least 1"));
        }
        let one = CoreEnv::new(kind, text, scheme, draws)?;
        Ok(CoreVecEnv { envs: vec![one.env; n], site: one.site, hu: vec![None; n], seed: 0, episode: vec![0; n], needs_reset: vec![false; n] })
    }

    fn reset(&mut self, py: Python<'_>, seed: u64, obs: &Bound<'_, PyAny>) -> PyResult<()> {
        self.seed = seed;
        let n = self.envs.len();
        let mut o = vec![0.0f32; n * OBS_TOTAL];
        for i in 0..n {
            self.episode[i] = 0;
            self.needs_reset[i] = false;
            self.reset_one(i)?;
            self.hu[i] = Some(observe_all(&self.envs[i], &mut o[i * OBS_TOTAL..(i + 1) * OBS_TOTAL]));
        }
        write_buf(py, obs, &o, "obs")
    }

    /// `actions`: float32 (n, ACT_TOTAL); writes `obs` (n, OBS_TOTAL), `rec` (n, REC) and the
    /// centralised rewards of kind `reward` (float64, n). A sub-environment reset by this call
    /// has an all-zero record with `slot` = -1 and reward 0.
    #[pyo3(signature = (actions, obs, rec, rewards, reward = 0))]
    fn step(&mut self, py: Python<'_>, actions: &Bound<'_, PyAny>, obs: &Bound<'_, PyAny>, rec: &Bound<'_, PyAny>, rewards: &Bound<'_, PyAny>, reward: u8) -> PyResult<()> {
        let n = self.envs.len();
        let buf = PyBuffer::<f32>::get(actions).map_err(|e| PyTypeError::new_err(format!("`actions` must be a float32 buffer: {e}")))?;
        if buf.item_count() != n * ACT_TOTAL {
            return Err(PyValueError::new_err(format!("`actions` has {} values, expected {n}×{ACT_TOTAL}", buf.item_count())));
        }
        let mut a = vec![0.0f32; n * ACT_TOTAL];
        buf.copy_to_slice(py, &mut a)?;
        let mut o = vec![0.0f32; n * OBS_TOTAL];
        let mut r = vec![0.0f64; n * REC];
        let mut scalar = vec![0.0f64; n];
        for i in 0..n {
            let ri: &mut [f64; REC] = (&mut r[i * REC..(i + 1) * REC]).try_into().expect("record width");
            if self.needs_reset[i] {
                self.episode[i] += 1;
                self.reset_one(i)?;
                self.needs_reset[i] = false;
                ri[at("slot")] = -1.0;
                ri[at("sixdma_due")] = self.envs[i].sixdma_due() as u8 as f64;
            } else {
                let ai: &[f32; ACT_TOTAL] = (&a[i * ACT_TOTAL..(i + 1) * ACT_TOTAL]).try_into().expect("action width");
                let hu = self.hu[i].take();
                play_slot(&mut self.envs[i], ai, ri, hu.as_ref()).map_err(env_err)?;
                scalar[i] = scalar_reward(ri, reward);
                self.needs_reset[i] = self.envs[i].done();
            }
            self.hu[i] = Some(observe_all(&self.envs[i], &mut o[i * OBS_TOTAL..(i + 1) * OBS_TOTAL]));
        }
        write_buf(py, obs, &o, "obs")?;
        write_buf(py, rec, &r, "rec")?;
        write_buf(py, rewards, &scalar, "rewards")
    }

    /// Trace hash of each sub-environment's current (or just finished) episode.
    fn trace_hashes(&self) -> Vec<u64> {
        self.envs.iter().map(|e| e.trace_hash()).collect()
    }

    /// The seed each sub-environment's current episode was reset with.
    fn seeds(&self) -> Vec<u64> {
        (0..self.envs.len()).map(|i| self.seed_of(i)).collect()
    }

    fn observation_bounds(&self) -> (Vec<f32>, Vec<f32>) {
        observation_bounds(&self.envs[0], self.site.as_ref())
    }
}

/// `sixdma channel` on JSON text: the report as JSON text (the CLI's output).
#[pyfunction]
fn channel_json(text: &str) -> PyResult<String> {
    let report = sixdma_host::slot::state::channel_command(text).map_err(py_err)?;
    serde_json::to_string(&report).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// `sixdma beams` on JSON text: the report as JSON text (the CLI's output).
#[pyfunction]
fn beams_json(py: Python<'_>, text: &str) -> PyResult<String> {
    let report = py.detach(|| sixdma_host::slot::beams::beams_command(text)).map_err(py_err)?;
    serde_json::to_string(&report).map_err(|e| PyValueError::new_err(e.to_string()))
}

fn parse_mode(mode: &str) -> PyResult<InferenceMode> {
    match mode {
        "f32" => Ok(InferenceMode::F32),
        "fixed" | "q16" | "q16.16" => Ok(InferenceMode::Fixed),
        _ => Err(PyValueError::new_err(format!("`mode` must be \"f32\" or \"fixed\" (got {mode:?})"))),
    }
}

/// Exported weight blobs, run through the core's controller (`Controller::load`, `run_slot`).
#[pyclass(module = "sixdma._core")]
struct CoreController {
    weights: firmware_sim::weights::WeightSet,
    mode: InferenceMode,
    scheme: Scheme,
}

impl CoreController {
    fn controller(&self) -> PyResult<Controller<'_>> {
        self.weights.controller(self.mode).map_err(|e| PyValueError::new_err(e.to_string()))
    }
}

#[pymethods]
impl CoreController {
    /// Loads `weights_dir` (the six `*.blob` files of `sixdma export`) and verifies every blob.
    #[new]
    fn new(weights_dir: &str, mode: &str) -> PyResult<Self> {
        let mode = parse_mode(mode)?;
        let weights = firmware_sim::weights::WeightSet::load_dir(std::path::Path::new(weights_dir))
            .map_err(|e| PyValueError::new_err(format!("`weights_dir`: {e}")))?;
        let scheme = weights.controller(mode).map_err(|e| PyValueError::new_err(format!("`weights_dir`: {e}")))?.scheme();
        Ok(CoreController { weights, mode, scheme })
    }

    #[getter]
    fn scheme(&self) -> &'static str {
        scheme_name(self.scheme)
    }
    #[getter]
    fn mode(&self) -> &'static str {
        self.mode.name()
    }
    #[getter]
    fn blob_crcs(&self) -> PyResult<Vec<u32>> {
        Ok(self.controller()?.blob_crcs().to_vec())
    }
    #[getter]
    fn beam_head(&self) -> PyResult<&'static str> {
        Ok(match self.controller()?.beam_head() {
            sixdma_core::beam_head::BeamHead::Direct => "direct",
            sixdma_core::beam_head::BeamHead::Structured => "structured",
        })
    }

    /// The actors' outputs (before the shield) for flat observations (float32, OBS_TOTAL),
    /// written as flat actions (float32, ACT_TOTAL).
    fn act(&self, py: Python<'_>, obs: &Bound<'_, PyAny>, action: &Bound<'_, PyAny>) -> PyResult<()> {
        let o = read_f32::<OBS_TOTAL>(py, obs, "obs")?;
        let ctrl = self.controller()?;
        if ctrl.uav_layout() == sixdma_core::scenario::UavLayout::Station {
            // The flat observations are layout 2's; the stations come from the scenario.
            return Err(PyValueError::new_err(
                "this controller runs on observation layout 4 (hover stations, `train --uav-stations`), which it writes from the scenario itself: play it with step()",
            ));
        }
        let mut a = [0.0f32; ACT_TOTAL];
        let ob: [f32; OBS_BEAM] = core::array::from_fn(|i| o[OBS_BEAM_AT + i]);
        // Each UAV actor on its own layout: a neighbours controller takes the other UAVs'
        // relative positions from their o_k, as the firmware's controller does.
        let observation = sixdma_core::slot::Observation {
            uav: core::array::from_fn(|m| core::array::from_fn(|i| o[m * OBS_UAV + i])),
            beam: ob,
        };
        for m in 0..UAVS {
            a[m * ACT_UAV..(m + 1) * ACT_UAV].copy_from_slice(&ctrl.infer_uav_in(m, &observation).action);
        }
        a[ACT_BEAM_AT..ACT_SIXDMA_AT].copy_from_slice(&ctrl.infer_beam(&ob).action);
        let os: [f32; OBS_SIXDMA] = core::array::from_fn(|i| o[OBS_SIXDMA_AT + i]);
        a[ACT_SIXDMA_AT..].copy_from_slice(&ctrl.infer_sixdma(&os).action);
        write_buf(py, action, &a, "action")
    }

    /// One slot of `env` played by the controller (`run_slot`: observe, infer, shield, sensing
    /// guard, apply); writes the next observations and the record as `CoreEnv.step` does.
    fn run_slot(&self, py: Python<'_>, env: &Bound<'_, CoreEnv>, obs: &Bound<'_, PyAny>, rec: &Bound<'_, PyAny>) -> PyResult<bool> {
        let ctrl = self.controller()?;
        let mut core = env.borrow_mut();
        if core.env.scheme() != self.scheme {
            return Err(PyValueError::new_err(format!(
                "the weights are for scheme {:?}, the environment runs {:?}",
                scheme_name(self.scheme),
                scheme_name(core.env.scheme())
            )));
        }
        // The environment must play the controller's mission (its blobs' stations included).
        let mission = ctrl.mission(core.env.scenario()).map_err(|e| PyValueError::new_err(e.to_string()))?;
        if mission != *core.env.scenario() {
            return Err(PyValueError::new_err(
                "the environment's scenario has no `uav.hover_layout_m`, and this controller's blobs carry their own stations: build the environment from a scenario with them (evaluate() and trace() add them)",
            ));
        }
        let before = *core.env.metrics();
        let core = &mut *core;
        let r = run_slot(&ctrl, &mut core.state, &mut core.env, &mut NoHooks).map_err(env_err)?;
        let mut out = [0.0f64; REC];
        record_from_controller(&mut out, &core.env, &before, &r);
        let mut o = [0.0f32; OBS_TOTAL];
        core.hu = Some(observe_all(&core.env, &mut o));
        write_buf(py, obs, &o, "obs")?;
        write_buf(py, rec, &out, "rec")?;
        Ok(core.env.done())
    }

    /// Whole episodes through the core (seeds `seed`, `seed + 1`, …): per episode the
    /// environment's metrics, the controller's own audit and the trace hash.
    fn evaluate<'py>(&self, py: Python<'py>, kind: &str, text: &str, episodes: u32, seed: u64) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let (scenario, _) = scenario_from(kind, text).map_err(py_err)?;
        let ctrl = self.controller()?;
        // A site controller plays a scenario without stations with its blobs' own.
        let scenario = ctrl.mission(&scenario).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let mut env = Env::new(scenario, self.scheme).map_err(|e| PyValueError::new_err(format!("invalid scenario: {e}")))?;
        let mut rows = Vec::new();
        for e in 0..episodes {
            let s = seed.wrapping_add(e as u64);
            env.reset(s);
            let mut summary = RunSummary::default();
            let mut guarded = 0u32;
            let mut state = ControllerState::new();
            while !env.done() {
                let r = run_slot(&ctrl, &mut state, &mut env, &mut NoHooks).map_err(env_err)?;
                guarded += r.command.shield_beam.has(sixdma_core::shield::ShieldReport::SENSING_GUARDED) as u32;
                summary.record(&r);
            }
            summary.finish_episode(&env);
            let d = metrics_dict(py, env.metrics())?;
            d.set_item("seed", s)?;
            d.set_item("trace_hash", env.trace_hash())?;
            d.set_item("controller_hard_violations", summary.hard_violations())?;
            d.set_item("inference_fallbacks", summary.inference_fallbacks)?;
            d.set_item("sensing_guarded_slots", guarded)?;
            rows.push(d);
        }
        Ok(rows)
    }

    /// The bit-exact text trace of one episode (firmware-sim/README.md), as `cargo xtask sim`
    /// and the firmware write it.
    fn trace(&self, kind: &str, text: &str, seed: u64) -> PyResult<String> {
        let (scenario, _) = scenario_from(kind, text).map_err(py_err)?;
        let ctrl = self.controller()?;
        // A site controller plays a scenario without stations with its blobs' own.
        let scenario = ctrl.mission(&scenario).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let mut env = Env::new(scenario, self.scheme).map_err(|e| PyValueError::new_err(format!("invalid scenario: {e}")))?;
        env.reset(seed);
        let mut writer = TraceWriter::new(String::new());
        let _ = writer.header(&ctrl, seed);
        let mut summary = RunSummary::default();
        let mut state = ControllerState::new();
        while !env.done() {
            let r = run_slot(&ctrl, &mut state, &mut env, &mut NoHooks).map_err(env_err)?;
            summary.record(&r);
            let _ = writer.slot(&r);
        }
        summary.finish_episode(&env);
        let _ = writer.end(&summary);
        Ok(writer.into_inner())
    }
}

/// Writes the firmware simulation's seeded random weight set (for tests and examples).
#[pyfunction]
#[pyo3(signature = (weights_dir, seed, storage = "f32", scheme = "proposed"))]
fn write_random_weights(weights_dir: &str, seed: u64, storage: &str, scheme: &str) -> PyResult<()> {
    let storage = match storage {
        "f32" => sixdma_core::mlp::Numeric::F32,
        "q16" | "fixed" => sixdma_core::mlp::Numeric::Q16_16,
        _ => return Err(PyValueError::new_err(format!("`storage` must be \"f32\" or \"q16\" (got {storage:?})"))),
    };
    firmware_sim::weights::WeightSet::random(seed, storage, parse_scheme(scheme)?)
        .write_dir(std::path::Path::new(weights_dir))
        .map_err(|e| PyValueError::new_err(format!("`weights_dir`: {e}")))
}

fn layout(fields: &[(&str, usize)]) -> Vec<(String, usize, usize)> {
    let mut at = 0;
    fields
        .iter()
        .map(|(k, w)| {
            let row = (k.to_string(), at, *w);
            at += w;
            row
        })
        .collect()
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<CoreEnv>()?;
    m.add_class::<CoreVecEnv>()?;
    m.add_class::<CoreController>()?;
    m.add_function(wrap_pyfunction!(channel_json, m)?)?;
    m.add_function(wrap_pyfunction!(beams_json, m)?)?;
    m.add_function(wrap_pyfunction!(write_random_weights, m)?)?;
    let agents: Vec<(String, usize)> =
        (0..UAVS).map(|i| (format!("uav_{i}"), ACT_UAV)).chain([("beam".to_string(), ACT_BEAM), ("sixdma".to_string(), ACT_SIXDMA)]).collect();
    let a: Vec<(&str, usize)> = agents.iter().map(|(k, w)| (k.as_str(), *w)).collect();
    m.add("ACTION_LAYOUT", layout(&a))?;
    let obs: Vec<(&str, usize)> = agents
        .iter()
        .map(|(k, _)| (k.as_str(), if k == "beam" { OBS_BEAM } else if k == "sixdma" { OBS_SIXDMA } else { OBS_UAV }))
        .collect();
    m.add("OBSERVATION_LAYOUT", layout(&obs))?;
    m.add("RECORD_LAYOUT", layout(RECORD_FIELDS))?;
    m.add("ACT_TOTAL", ACT_TOTAL)?;
    m.add("OBS_TOTAL", OBS_TOTAL)?;
    m.add("RECORD_LEN", REC)?;
    m.add("CONSTRAINT_NAMES", ConstraintKind::ALL.iter().map(|k| k.name()).collect::<Vec<_>>())?;
    m.add("HARD_CONSTRAINTS", ConstraintKind::ALL.iter().map(|k| k.is_hard()).collect::<Vec<_>>())?;
    m.add("UAVS", UAVS)?;
    m.add("ANTENNAS", ANTENNAS)?;
    m.add("TARGETS", TARGETS)?;
    m.add("FINGERPRINT", sixdma_core::scenario::FINGERPRINT)?;
    m.add("DEFAULT_SCENARIO_TOML", scenario_file::DEFAULT_TOML)?;
    Ok(())
}
